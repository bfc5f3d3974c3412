"""The example plugin's camera model meets camgeo's camera contract: its whole test is one call."""

from dac_plugin_example.camera import Equisolid

from camgeo.testing import check_camera_model


def test_equisolid_meets_the_camera_contract() -> None:
    check_camera_model(Equisolid)
