"""A photo's camera from its EXIF: the focal length in pixels, the orientation, and ``dac predict --camera exif``.

The photos are written here with Pillow's EXIF writer; Pillow's own ``ImageOps.exif_transpose`` is the
reference for the orientations.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np
import pytest

import camgeo
from camgeo.io import CameraFileError
from camgeo.io.exif import ORIENTATIONS, read_exif, upright

Image = pytest.importorskip("PIL.Image")
from PIL import ImageOps  # noqa: E402
from PIL.TiffImagePlugin import IFDRational  # noqa: E402

EXIF_IFD = 0x8769


def photo(path: Path, size=(40, 30), orientation: Optional[int] = None, ifd0: Optional[Dict[int, Any]] = None,
          exif: Optional[Dict[int, Any]] = None, seed: int = 0) -> np.ndarray:
    """Write a random RGB photo with the given EXIF tags; return its stored pixels."""
    rgb = (np.random.default_rng(seed).random((size[1], size[0], 3)) * 255).astype(np.uint8)
    im = Image.fromarray(rgb)
    tags = im.getexif()
    if orientation is not None:
        tags[0x0112] = orientation
    for k, v in {0x010F: "Test", **(ifd0 or {})}.items():  # Pillow writes no Exif sub-IFD under an empty IFD0
        tags[k] = v
    sub = tags.get_ifd(EXIF_IFD)
    for k, v in (exif or {}).items():
        sub[k] = v
    im.save(path, exif=tags)
    return rgb


@pytest.mark.parametrize("orientation", sorted(ORIENTATIONS))
def test_upright_turns_as_pillow_does(tmp_path, orientation):
    path = tmp_path / "o.png"
    rgb = photo(path, size=(7, 4), orientation=orientation)
    with Image.open(path) as im:
        ref = np.asarray(ImageOps.exif_transpose(im))
    assert np.array_equal(upright(rgb, orientation), ref)
    e = read_exif(path)
    assert e.orientation == orientation
    assert e.upright_size() == (ref.shape[1], ref.shape[0])
    from dac_models.infer import load_image

    assert np.array_equal(load_image(path, upright=True), ref)
    assert np.array_equal(load_image(path), rgb)  # the default: the stored pixels


def test_35mm_equivalent_focal_is_the_diagonal_ratio(tmp_path):
    # a 36 x 24 mm frame at 100 px/mm is 3600 x 2400 px: a 50 mm lens is 5000 px; shrink it 20x -> 250 px
    path = tmp_path / "ff.jpg"
    photo(path, size=(180, 120), exif={0xA405: 50})
    cam = camgeo.camera_from_exif(path)
    assert cam.model == "pinhole" and (cam.width, cam.height) == (180, 120)
    assert cam.params["fx"] == pytest.approx(250.0, rel=1e-12) and cam.params["fy"] == cam.params["fx"]
    assert (cam.params["cx"], cam.params["cy"]) == (89.5, 59.5)
    # the same lens on a phone's 4:3 sensor: f = 50 * diagonal / 43.27 mm
    path = tmp_path / "phone.jpg"
    photo(path, size=(400, 300), orientation=6, exif={0xA405: 26, 0x920A: IFDRational(425, 100)},
          ifd0={0x010F: "Acme", 0x0110: "Phone 9"})
    e = read_exif(path)
    assert (e.make, e.model, e.focal_mm) == ("Acme", "Phone 9", 4.25)
    f = 26 * 500 / math.hypot(36, 24)
    up = e.camera()
    assert (up.width, up.height) == (300, 400) and up.params["fx"] == pytest.approx(f, rel=1e-12)
    stored = e.camera(upright=False)
    assert (stored.width, stored.height) == (400, 300) and stored.params["fx"] == up.params["fx"]
    assert "35 mm equivalent 26 mm" in e.describe() and "rotated 90 degrees clockwise" in e.describe()


def test_focal_plane_resolution_scaled_to_a_resized_photo(tmp_path):
    # 50 mm on a 6000 px wide, 23.5 mm sensor (6000 / 2.35 px per cm), saved at 600 px wide: f = 50 * 255.3 / 10
    path = tmp_path / "dslr.jpg"
    photo(path, size=(600, 400), exif={0x920A: IFDRational(50, 1), 0xA20E: IFDRational(600000, 235),
                                       0xA210: 3, 0xA002: 6000})
    e = read_exif(path)
    assert e.focal_35mm is None and e.focal_plane_px_per_mm == pytest.approx(6000 / 23.5)
    assert e.camera().params["fx"] == pytest.approx(50 * 6000 / 23.5 / 10, rel=1e-12)


def test_missing_or_bad_focal_says_what_is_missing(tmp_path):
    path = tmp_path / "nosensor.jpg"
    photo(path, exif={0x920A: IFDRational(50, 1)})
    with pytest.raises(CameraFileError, match="nosensor.jpg.*FocalLength 50 mm but not the sensor's size"):
        camgeo.camera_from_exif(path)
    bare = tmp_path / "bare.png"
    photo(bare)
    assert read_exif(bare).orientation == 1
    with pytest.raises(CameraFileError, match="bare.png.*no focal length in pixels"):
        read_exif(bare).camera()
    odd = tmp_path / "odd.jpg"  # a zero denominator, an orientation out of range, a 0 mm equivalent
    photo(odd, orientation=9, exif={0x920A: IFDRational(50, 0), 0xA405: 0})
    e = read_exif(odd)
    assert (e.orientation, e.focal_mm, e.focal_35mm) == (1, None, None)
    (tmp_path / "text.jpg").write_text("not an image")
    with pytest.raises(CameraFileError, match="text.jpg: not an image"):
        read_exif(tmp_path / "text.jpg")
    with pytest.raises(CameraFileError, match="no such image file"):
        read_exif(tmp_path / "absent.jpg")
    with pytest.raises(ValueError, match="orientation must be"):
        upright(np.zeros((2, 2)), 0)


# -- dac predict --camera exif -------------------------------------------------------------------------------
def _predict(argv, capsys):
    from dac_models.cli import main

    rc = main(["predict", *map(str, argv), "--random-init", "--no-ply", "--no-preview", "--no-progress"])
    out, err = capsys.readouterr()
    return rc, out, err


def test_dac_predict_camera_exif_predicts_the_upright_photo(tmp_path, capsys):
    a, b = tmp_path / "a.jpg", tmp_path / "b.jpg"
    photo(a, size=(64, 48), orientation=6, exif={0xA405: 24})
    photo(b, size=(64, 48), exif={0xA405: 20}, seed=1)
    rc, out, err = _predict([a, b, "--camera", "exif", "-o", tmp_path / "out"], capsys)
    assert rc == 0, err
    assert "a.jpg: pinhole from EXIF (35 mm equivalent 24 mm)" in out and "rotated 90 degrees clockwise" in out
    assert "b.jpg: pinhole from EXIF (35 mm equivalent 20 mm)" in out
    assert np.load(tmp_path / "out" / "a_range.npy").shape == (64, 48)  # upright: portrait
    assert np.load(tmp_path / "out" / "b_range.npy").shape == (48, 64)
    meta = json.loads((tmp_path / "out" / "a_meta.json").read_text())
    assert camgeo.camera_from_dict(meta["camera"]) == camgeo.camera_from_exif(a)
    assert meta["camera_source"] == "exif"


def test_dac_predict_camera_exif_errors_name_the_photo(tmp_path, capsys):
    good, bare = tmp_path / "good.jpg", tmp_path / "bare.jpg"
    photo(good, exif={0xA405: 28})
    photo(bare)
    rc, _, err = _predict([good, bare, "--camera", "exif", "-o", tmp_path / "out"], capsys)
    assert rc != 0 and "bare.jpg: its EXIF has no focal length" in err and "camgeo calibrate" in err
    assert not (tmp_path / "out" / "good_range.npy").exists()  # checked before anything is predicted
    rc, _, err = _predict([good, "--camera", "exif", "--image-size", "40x30", "-o", tmp_path / "out"], capsys)
    assert rc != 0 and "drop --image-size" in err
    from dac_models.cli import main

    rc = main(["demo", "--image", str(good), "--camera", "exif", "-o", str(tmp_path / "demo")])
    assert rc != 0 and "--camera exif" in capsys.readouterr().err


# -- the web demo ------------------------------------------------------------------------------------------
def test_web_demo_reads_photos_upright_and_takes_their_exif_pinhole(tmp_path):
    pytest.importorskip("gradio")
    from dac_models.web.app import DemoApp
    from dac_models.web.inputs import EXIF, PINHOLE, WebInputError, camera_choices, read_photo
    from dac_models.web.store import TempStore

    assert camera_choices()[0] == EXIF  # the page's first choice and default
    phone = tmp_path / "phone.jpg"
    rgb = photo(phone, size=(64, 48), orientation=8, exif={0xA405: 24})
    with Image.open(phone) as im:
        shown = np.asarray(ImageOps.exif_transpose(im))  # what a browser shows
    got = read_photo(phone)
    assert got.image.shape == (64, 48, 3) and got.turned == "rotated 90 degrees counter-clockwise"
    assert np.array_equal(got.image, shown) and not np.array_equal(got.image.shape, rgb.shape)

    app = DemoApp(random_init="dac_tiny", store=TempStore(tmp_path / "store"), device="cpu")
    try:
        res = app.predict(phone, camera=EXIF)
        assert res.camera == camgeo.camera_from_exif(phone) and res.prediction.range.shape == (64, 48)
        assert any("pinhole from EXIF (35 mm equivalent 24 mm)" in n for n in res.notes)
        res = app.predict(phone, camera=PINHOLE, fov_deg=70)  # the slider's pinhole, said to be turned
        assert res.camera.width == 48 and any("turned upright" in n for n in res.notes)
        bare = tmp_path / "bare.png"
        photo(bare, size=(64, 48))
        res = app.predict(bare, camera=EXIF, fov_deg=70)  # no EXIF focal: the slider's field of view, said
        assert res.camera == app.predict(bare, camera=PINHOLE, fov_deg=70).camera
        assert any("no EXIF focal length" in n and "70 deg" in n for n in res.notes)
        cam_file = tmp_path / "cam.json"  # calibrated on the stored 64x48 pixels: refused, and why
        camgeo.save_camera(camgeo.camera_from_exif(phone, upright=False), cam_file)
        from dac_models.web.inputs import CAMERA_FILE

        with pytest.raises(WebInputError, match="describes 64x48 images but the photo 'phone.jpg' is 48x64.*"
                                                "turned upright as its EXIF orientation says"):
            app.predict(phone, camera=CAMERA_FILE, camera_file=str(cam_file), camera_file_name="cam.json")
    finally:
        app.close()


def test_dac_predict_reads_a_photo_upright_when_only_that_fits_its_camera_file(tmp_path, capsys):
    phone, level = tmp_path / "phone.jpg", tmp_path / "level.jpg"
    stored = photo(phone, size=(64, 48), orientation=6, exif={0xA405: 24})
    photo(level, size=(48, 64), seed=2)  # a portrait photo stored upright: as it is
    portrait = tmp_path / "portrait.json"  # calibrated on upright (48x64) photos, e.g. read by cv2.imread
    camgeo.save_camera(camgeo.camera_from_exif(phone), portrait)
    rc, out, err = _predict([phone, level, "--camera", portrait, "-o", tmp_path / "out"], capsys)
    assert rc == 0, err
    assert "phone.jpg: stored 64x48, its EXIF orientation turns it to 48x64, which" in out and "read upright" in out
    assert "level.jpg" not in out
    assert np.load(tmp_path / "out" / "phone_range.npy").shape == (64, 48)
    assert json.loads((tmp_path / "out" / "phone_meta.json").read_text())["upright"] is True
    assert "upright" not in json.loads((tmp_path / "out" / "level_meta.json").read_text())
    landscape = tmp_path / "landscape.json"  # calibrated on the stored pixels: they fit, nothing is turned
    camgeo.save_camera(camgeo.camera_from_exif(phone, upright=False), landscape)
    rc, out, err = _predict([phone, "--camera", landscape, "-o", tmp_path / "out2"], capsys)
    assert rc == 0 and "read upright" not in out
    assert np.load(tmp_path / "out2" / "phone_range.npy").shape == stored.shape[:2]
    other = tmp_path / "other.json"  # neither size fits: the stored size is the one reported
    camgeo.save_camera(camgeo.Pinhole(width=100, height=30, fx=50, fy=50, cx=49.5, cy=14.5), other)
    rc, _, err = _predict([phone, "--camera", other, "-o", tmp_path / "out3"], capsys)
    assert rc != 0 and "the image is 64x48 (WxH) but the camera is 100x30" in err


# -- dac predict --camera auto: the EXIF pinhole refined by the photo's straight lines -------------------------
def _room_photo(path: Path, f35: Optional[float], seed: int = 3) -> camgeo.CameraModel:
    from camgeo.calib._room import render_room_scene

    true = camgeo.Pinhole(width=320, height=240, fx=200, fy=200, cx=159.5, cy=119.5)
    img = render_room_scene(true, seed=seed, yaw=0.4, pitch=0.1, roll=0.03).image
    im = Image.fromarray(np.repeat(img[..., None], 3, axis=2))
    tags = im.getexif()
    tags[0x010F] = "Test"  # Pillow writes no Exif sub-IFD under an empty IFD0
    if f35 is not None:
        tags.get_ifd(EXIF_IFD)[0xA405] = f35
    im.save(path, exif=tags)
    return true


def test_camera_from_photo_refines_the_exif_focal_with_lines(tmp_path):
    from dac_models.infer import camera_from_photo, load_image

    path = tmp_path / "room.png"
    true = _room_photo(path, 27)  # an integer tag (EXIF SHORT): 27 mm is 249.6 px here, the truth 200 px
    e = read_exif(path)
    assert e.camera().params["fx"] == pytest.approx(27 * 400 / math.hypot(36, 24), rel=1e-12)
    found = camera_from_photo(load_image(path, upright=True), e)
    assert found.source == "lines" and "starting from the EXIF focal length" in found.note
    assert found.camera.params["fx"] == pytest.approx(true.params["fx"], rel=0.02)  # 25 % off -> within 2 %
    noise = tmp_path / "noise.png"  # no straight lines: the EXIF pinhole as it is, said; without EXIF an error
    photo(noise, size=(320, 240), exif={0xA405: 24})
    found = camera_from_photo(load_image(noise, upright=True), read_exif(noise))
    assert found.source == "exif" and "the lines could not refine the camera (too few straight lines" in found.note
    assert found.camera == camgeo.camera_from_exif(noise)
    with pytest.raises(camgeo.EstimationError):
        camera_from_photo(load_image(noise), None)


def test_dac_predict_camera_auto(tmp_path, capsys):
    room, noise = tmp_path / "room.png", tmp_path / "noise.png"
    true = _room_photo(room, None)  # no EXIF: starts from a 60 deg pinhole
    rc, out, err = _predict([room, "--camera", "auto", "-o", tmp_path / "out"], capsys)
    assert rc == 0, err
    assert "room.png: camera estimated from the photo's straight lines, starting from a 60 deg pinhole" in out
    meta = json.loads((tmp_path / "out" / "room_meta.json").read_text())
    assert meta["camera_source"] == "auto"
    assert meta["camera"]["params"]["fx"] == pytest.approx(true.params["fx"], rel=0.02)
    photo(noise, size=(320, 240))
    rc, _, err = _predict([room, noise, "--camera", "auto", "-o", tmp_path / "out2"], capsys)
    assert rc != 0 and "--camera auto: " in err and "noise.png: no camera" in err and "no EXIF focal length" in err
    assert not (tmp_path / "out2").exists() or not any((tmp_path / "out2").iterdir())


# -- HEIF photos (pillow-heif, the heif extra) -----------------------------------------------------------------
def test_heif_photos_are_read_with_their_exif(tmp_path, capsys):
    pillow_heif = pytest.importorskip("pillow_heif")
    pillow_heif.register_heif_opener()
    folder = tmp_path / "photos"
    folder.mkdir()
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :32] = (200, 40, 20)  # two flat halves: survive the lossy codec
    rgb[:, 32:] = (20, 90, 220)
    im = Image.fromarray(rgb)
    tags = im.getexif()
    tags[0x010F] = "Test"
    tags.get_ifd(EXIF_IFD)[0xA405] = 24
    im.save(folder / "IMG_0001.HEIC", exif=tags, quality=95)
    from dac_models.infer import image_size, load_image

    got = load_image(folder / "IMG_0001.HEIC")
    assert got.shape == (48, 64, 3) and np.abs(got.astype(int) - rgb).mean() < 6
    assert image_size(folder / "IMG_0001.HEIC") == (64, 48)
    e = read_exif(folder / "IMG_0001.HEIC")
    assert e.focal_35mm == 24 and e.orientation == 1  # HEIF rotates in its container, never by EXIF
    rc, out, err = _predict([folder, "--camera", "exif", "-o", tmp_path / "out"], capsys)  # found in a folder
    assert rc == 0, err
    assert "IMG_0001.HEIC: pinhole from EXIF (35 mm equivalent 24 mm)" in out
    assert np.load(tmp_path / "out" / "IMG_0001_range.npy").shape == (48, 64)


def test_heif_without_pillow_heif_names_the_extra(tmp_path):
    import subprocess
    import sys

    bogus = tmp_path / "x.heic"
    bogus.write_bytes(b"\x00\x00\x00\x18ftypheic" + bytes(64))
    code = ("import sys; sys.modules['pillow_heif'] = None\n"
            "from dac_models.infer import load_image\n"
            f"load_image({str(bogus)!r})")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode != 0
    assert "ModuleNotFoundError" in res.stderr and "needs pillow-heif" in res.stderr
    assert "camgeo-dac[heif]" in res.stderr


# -- camgeo info / convert --exif: a camera file from a photo ---------------------------------------------------
def test_camgeo_commands_take_a_photos_exif_camera(tmp_path, capsys):
    from camgeo.cli.app import main

    phone = tmp_path / "phone.jpg"
    photo(phone, size=(64, 48), orientation=6, exif={0xA405: 24})
    assert main(["info", "--exif", str(phone)]) == 0
    out = capsys.readouterr().out
    assert "pinhole from EXIF (35 mm equivalent 24 mm)" in out and "pinhole camera, 48 x 64 px" in out
    cam_file = tmp_path / "cam.yaml"
    assert main(["convert", "--exif", str(phone), "-o", str(cam_file)]) == 0
    assert camgeo.load_camera(cam_file) == camgeo.camera_from_exif(phone)
    capsys.readouterr()
    assert main(["info", "--exif", str(phone), "--example", "kb_fisheye_200"]) == 2
    assert "give one of CAMERA, --example NAME or --exif PHOTO, not both --example and --exif" in capsys.readouterr().err
    bare = tmp_path / "bare.jpg"
    photo(bare)
    assert main(["info", "--exif", str(bare)]) == 1
    assert "bare.jpg: its EXIF has no focal length in pixels" in capsys.readouterr().err
