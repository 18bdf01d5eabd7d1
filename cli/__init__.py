"""ssaopost's click front end (installed as ``ssaopost_cli``). Imports nothing heavy at load."""
