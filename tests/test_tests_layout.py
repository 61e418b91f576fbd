"""The tests mirror ``src/``: ``tests/<package>/test_<module>.py``, one convention."""

from pathlib import Path

TESTS = Path(__file__).resolve().parent
PACKAGE = TESTS.parent / "src" / "servocell"
# not a package of servocell: the golden results of make run, checked across packages
OWN_FOLDERS = {"golden"}


def _test_folders():
    return sorted({p.parent for p in TESTS.rglob("test_*.py")} - {TESTS})


def test_every_test_folder_is_a_package_of_servocell():
    stray = [
        str(d.relative_to(TESTS))
        for d in _test_folders()
        if not (PACKAGE / d.relative_to(TESTS)).is_dir() and d.name not in OWN_FOLDERS
    ]
    assert not stray, f"test folders without a package in src/servocell: {stray}"


def test_no_test_file_repeats_its_package_in_its_name():
    repeated = [
        str(p.relative_to(TESTS)) for d in _test_folders() for p in d.glob(f"test_{d.name}_*.py")
    ]
    assert not repeated, f"name them tests/<package>/test_<module>.py: {repeated}"
