"""usable_cores: the affinity mask, capped by the cgroup CPU quota and $SERVOCELL_CORES."""

import pytest

import servocell.cores as cores
from servocell.errors import InputError


def _tree(tmp_path, proc_lines, files):
    root = tmp_path / "cgroup"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    root.mkdir(exist_ok=True)
    proc = tmp_path / "proc-cgroup"
    proc.write_text("\n".join(proc_lines) + "\n")
    return root, proc


def test_v2_quota_of_the_cgroup_and_its_ancestors_the_tightest_wins(tmp_path):
    root, proc = _tree(
        tmp_path,
        ["0::/user/job"],
        {"user/job/cpu.max": "150000 100000\n", "user/cpu.max": "300000 100000\n"},
    )
    assert cores.cgroup_cpu_limit(root, proc) == pytest.approx(1.5)
    (root / "user/cpu.max").write_text("50000 100000\n")
    assert cores.cgroup_cpu_limit(root, proc) == pytest.approx(0.5)


def test_no_limit_reads_as_none(tmp_path):
    root, proc = _tree(tmp_path, ["0::/a"], {"a/cpu.max": "max 100000\n"})
    assert cores.cgroup_cpu_limit(root, proc) is None
    assert cores.cgroup_cpu_limit(root, tmp_path / "missing") is None
    root, proc = _tree(tmp_path, ["garbage", "0::/b"], {})
    assert cores.cgroup_cpu_limit(root, proc) is None


def test_v1_quota(tmp_path):
    root, proc = _tree(
        tmp_path,
        ["4:cpu,cpuacct:/docker/x", "3:memory:/docker/x"],
        {
            "cpu,cpuacct/docker/x/cpu.cfs_quota_us": "200000\n",
            "cpu,cpuacct/docker/x/cpu.cfs_period_us": "100000\n",
        },
    )
    assert cores.cgroup_cpu_limit(root, proc) == pytest.approx(2.0)
    (root / "cpu,cpuacct/docker/x/cpu.cfs_quota_us").write_text("-1\n")
    assert cores.cgroup_cpu_limit(root, proc) is None


def test_v1_quota_of_a_parent_group_binds(tmp_path):
    root, proc = _tree(
        tmp_path,
        ["4:cpu,cpuacct:/docker/x"],
        {
            "cpu,cpuacct/docker/cpu.cfs_quota_us": "150000\n",
            "cpu,cpuacct/docker/cpu.cfs_period_us": "100000\n",
            "cpu,cpuacct/docker/x/cpu.cfs_quota_us": "-1\n",
            "cpu,cpuacct/docker/x/cpu.cfs_period_us": "100000\n",
        },
    )
    assert cores.cgroup_cpu_limit(root, proc) == pytest.approx(1.5)


def test_usable_cores_takes_the_smallest(monkeypatch):
    monkeypatch.setattr(cores, "_affinity", lambda: 8)
    monkeypatch.setattr(cores, "cgroup_cpu_limit", lambda: 2.5)
    monkeypatch.delenv(cores.ENV, raising=False)
    assert cores.usable_cores() == 3  # a fractional quota counts as its ceiling
    monkeypatch.setenv(cores.ENV, "2")
    assert cores.usable_cores() == 2
    monkeypatch.setenv(cores.ENV, "16")
    assert cores.usable_cores() == 3  # caps, never raises
    monkeypatch.setattr(cores, "cgroup_cpu_limit", lambda: 0.2)
    monkeypatch.setenv(cores.ENV, "")
    assert cores.usable_cores() == 1


@pytest.mark.parametrize("bad", ["0", "-1", "1.5", "two", "²"])
def test_a_bad_cap_names_the_variable(monkeypatch, bad):
    monkeypatch.setenv(cores.ENV, bad)
    with pytest.raises(InputError, match=r"^\$SERVOCELL_CORES: expected a whole number"):
        cores.usable_cores()


def test_thread_count_is_the_usable_cores_or_a_positive_int(monkeypatch):
    import numpy as np

    monkeypatch.setenv(cores.ENV, "1")
    assert cores.thread_count(None) == 1
    assert cores.thread_count(np.int64(3)) == 3
    for bad in (0, -2, 2.0, True, "2"):
        with pytest.raises(InputError) as err:
            cores.thread_count(bad, "threads")
        assert err.value.field == "threads"
