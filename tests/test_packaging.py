"""The installed package is lean: weights and settings, no training datasets."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_ships_weights_but_no_datasets(tmp_path):
    build = ROOT / "build"  # setuptools builds the wheel there: removed unless it was there
    had_build = build.exists()
    try:
        _build_wheel(tmp_path)
    finally:
        if not had_build:
            shutil.rmtree(build, ignore_errors=True)
    (wheel,) = tmp_path.glob("*.whl")

    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        installed_bytes = sum(info.file_size for info in archive.infolist())
    assert not [n for n in names if n.endswith(("dataset.npz", "checkpoint.pt"))]
    for model in (
        "experts/default/model.pt",
        "experts/amputation/model.pt",
        "meta/four_conditions/meta_model.pt",
    ):
        assert f"drake_metaloco/models/learned/{model}" in names
    assert "drake_metaloco/scenarios.yaml" in names
    assert installed_bytes < 15e6, installed_bytes


def _build_wheel(folder: Path) -> None:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(ROOT),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(folder),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
