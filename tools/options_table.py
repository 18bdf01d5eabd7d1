"""Print the README's option table from the click commands (so the README cannot drift).

    python tools/options_table.py            # print the table
    python tools/options_table.py --check README.md   # exit 1 if README's table differs

The table sits in README.md between the markers <!-- options:begin --> and <!-- options:end -->.
"""

from __future__ import annotations

import sys

import click

PIPE = "\\|"  # a literal | inside a markdown table cell
BEGIN, END = "<!-- options:begin -->", "<!-- options:end -->"


def table() -> str:
    from ssaopost_cli.apply import apply_cmd

    lines = ["| option | value | meaning (unit, default) |", "|---|---|---|"]
    for p in apply_cmd.params:
        if not isinstance(p, click.Option) or p.name in ("output_path",):
            continue
        names = ", ".join(f"`{o}`" for o in p.opts + p.secondary_opts)
        if p.is_flag:
            value = ""
        elif isinstance(p.type, click.Choice):
            value = "|".join(p.type.choices)
        else:
            value = p.metavar or p.type.name.upper()
        text = " ".join((p.help or "").split()).replace("|", PIPE)
        value = value.replace("|", PIPE) if value else ""
        lines.append(f"| {names} | {value} | {text} |")
    return "\n".join(lines)


def main(argv):
    t = table()
    if len(argv) >= 2 and argv[0] == "--check":
        text = open(argv[1]).read()
        try:
            current = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
        except IndexError:
            print(f"{argv[1]}: no {BEGIN} ... {END} block", file=sys.stderr)
            return 1
        if current != t.strip():
            print(f"{argv[1]}: option table is stale; run python tools/options_table.py", file=sys.stderr)
            return 1
        return 0
    print(t)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
