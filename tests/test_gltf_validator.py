"""Every GLB the project writes passes the Khronos glTF-Validator with zero errors."""

import json

from reference import random_model

from blendatten_core.io import write_glb
from blendatten_core.resources import default_face_path, default_model


def test_written_glbs_validate(validate, tmp_path, rng):
    face = default_model()
    posed = face.weight_vector({"jawOpen": 0.6, "eyeBlinkLeft": 1.0})
    write_glb(tmp_path / "face.glb", face)
    write_glb(tmp_path / "posed.glb", face, pose=posed)
    small = random_model(rng, n=40, m=3, faces=True)
    write_glb(tmp_path / "small.glb", small)
    reports = validate(
        default_face_path(), tmp_path / "face.glb", tmp_path / "posed.glb", tmp_path / "small.glb"
    )
    for report in reports:
        issues = report["issues"]
        errors = [m for m in issues["messages"] if m["severity"] == 0]
        assert issues["numErrors"] == 0, (report["file"], errors[:5])
        assert issues["numWarnings"] == 0, (report["file"], issues["messages"][:5])


def test_validator_catches_a_broken_file(validate, tmp_path):
    """The check can fail: a GLB whose accessor runs past its buffer is reported."""
    data = bytearray((default_face_path()).read_bytes())
    length = int.from_bytes(data[12:16], "little")
    document = json.loads(data[20 : 20 + length])
    document["accessors"][0]["count"] *= 1000
    text = json.dumps(document).encode()
    text += b" " * ((-len(text)) % 4)
    rest = data[20 + length :]
    broken = (
        b"glTF" + (2).to_bytes(4, "little") + (12 + 8 + len(text) + len(rest)).to_bytes(4, "little")
        + len(text).to_bytes(4, "little") + b"JSON" + text + rest
    )  # fmt: skip
    (tmp_path / "broken.glb").write_bytes(broken)
    (report,) = validate(tmp_path / "broken.glb")
    assert report["issues"]["numErrors"] > 0
