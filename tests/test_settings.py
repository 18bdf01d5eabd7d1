import pytest

from ssaopost.errors import SettingsError
from ssaopost.settings import AOSettings, CameraSettings, ChannelMap, DOFSettings


@pytest.mark.parametrize("cls, kw, option", [
    (AOSettings, {"radius": -1.0}, "--ao-radius"),
    (AOSettings, {"radius": float("nan")}, "--ao-radius"),
    (AOSettings, {"strength": 1.5}, "--ao-strength"),
    (AOSettings, {"quality": "extreme"}, "--ao-quality"),
    (AOSettings, {"method": "ssdo"}, "--ao-method"),
    (AOSettings, {"samples": 0}, "--ao-samples"),
    (AOSettings, {"grid": 0}, "--ao-grid"),
    (AOSettings, {"grid": 9}, "--ao-grid"),
    (AOSettings, {"grid": 2.0}, "--ao-grid"),
    (DOFSettings, {"fstop": 0.0}, "--fstop"),
    (DOFSettings, {"max_coc_px": 0.0}, "--max-coc"),
    (DOFSettings, {"max_coc_px": -3.0}, "--max-coc"),
    (DOFSettings, {"focus_distance": -2.0}, "--focus-distance"),
    (DOFSettings, {"blades": 2}, "--blades"),
    (CameraSettings, {"fov_deg": 180.0}, "--fov"),
    (CameraSettings, {"fov_deg": 0.0}, "--fov"),
    (CameraSettings, {"focal_length_mm": 0.0}, "--focal-length"),
    (CameraSettings, {"depth_kind": "ndc"}, "--depth-kind"),
    (CameraSettings, {"near": 2.0, "far": 1.0}, "--far"),
])
def test_invalid_settings_name_option_value_and_range(cls, kw, option):
    with pytest.raises(SettingsError) as err:
        cls(**kw)
    msg = str(err.value)
    assert option in msg
    assert repr(list(kw.values())[-1]) in msg or str(list(kw.values())[-1]) in msg
    assert "must" in msg


def test_settings_are_frozen_and_from_mapping_rejects_unknown_keys():
    s = AOSettings(radius=0.5)
    with pytest.raises(Exception):
        s.radius = 1.0  # type: ignore[misc]
    assert AOSettings.from_mapping({"radius": 0.5}) == s
    with pytest.raises(SettingsError, match="unknown key"):
        AOSettings.from_mapping({"radiuss": 0.5})


def test_channel_map_arity():
    with pytest.raises(SettingsError):
        ChannelMap(color=("R", "G"))
    with pytest.raises(SettingsError):
        ChannelMap(normals=("X", "Y"))
