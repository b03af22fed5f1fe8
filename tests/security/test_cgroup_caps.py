"""The CPU cap and the cgroup v2 path of `ai.process_cap`.  The v1 CPU cap is checked on the
host's own hierarchy; the v2 path (which this kind of host does not have: its cgroup2 mount holds
no controllers) on a stand-in directory with the files the kernel would show."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from ai import process_cap
from ai.process_cap import ProcessCap, _lookup_v2_root


def test_the_v1_cpu_cap_sets_the_quota_of_its_share(sandbox_host: None) -> None:
    cap = ProcessCap(0, cpus=0.5)
    try:
        assert cap.cpu_mode == "cgroup" or process_cap.cpu_enforcement() == "cgroup2"
        group = cap.cpu_group
        assert group is not None
        if cap.cpu_mode == "cgroup":
            assert (group / "cpu.cfs_period_us").read_text().strip() == "100000"
            assert (group / "cpu.cfs_quota_us").read_text().strip() == "50000"
        else:
            assert (group / "cpu.max").read_text().split() == ["50000", "100000"]
    finally:
        cap.remove(time.monotonic() + 1)
    assert cap.groups == []


def fake_v2(tmp_path: Path, delegated: str = "") -> tuple[Path, Path, Path]:
    mount = tmp_path / "unified"
    own = mount / "arena.service"
    own.mkdir(parents=True)
    (own / "cgroup.controllers").write_text("cpuset cpu io memory pids\n")
    (own / "cgroup.subtree_control").write_text(delegated)
    (own / "cgroup.procs").write_text("")
    mountinfo = tmp_path / "mountinfo"
    mountinfo.write_text(f"30 23 0:26 / {mount} rw,nosuid - cgroup2 cgroup2 rw\n"
                         f"31 23 0:27 / /sys/fs/cgroup/memory rw - cgroup cgroup rw,memory\n")
    cgroup = tmp_path / "cgroup"
    cgroup.write_text("4:memory:/\n0::/arena.service\n")
    return own, mountinfo, cgroup


def test_the_v2_root_is_this_process_cgroup_with_the_controllers_delegated(tmp_path: Path) -> None:
    own, mountinfo, cgroup = fake_v2(tmp_path)
    assert _lookup_v2_root(str(mountinfo), str(cgroup)) == own
    assert (own / "cgroup.subtree_control").read_text() == "+memory +pids +cpu"
    (own / "cgroup.controllers").write_text("cpu io\n")  # memory and pids not available: not usable
    assert _lookup_v2_root(str(mountinfo), str(cgroup)) is None


def test_a_v2_cap_is_one_group_with_pids_memory_and_cpu_limits(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    own, _, _ = fake_v2(tmp_path, delegated="memory pids cpu")
    monkeypatch.setitem(process_cap._roots, "v2", own)
    cap = ProcessCap(24, memory_bytes=256 << 20, cpus=1.5)
    assert (cap.mode, cap.memory_mode, cap.cpu_mode) == ("cgroup2", "cgroup2", "cgroup2")
    (group,) = cap.groups
    assert group.parent == own and group.name.startswith("arena-bot-")
    assert (group / "pids.max").read_text() == "24"
    assert (group / "memory.max").read_text() == str(256 << 20)
    assert (group / "cpu.max").read_text() == "150000 100000"
    (group / "memory.events").write_text("low 0\nhigh 0\nmax 5\noom 2\noom_kill 2\n")
    (group / "pids.events").write_text("max 7\n")
    assert (cap.memory_kills(), cap.refused_forks()) == (2, 7)
    assert process_cap.enforcement() == process_cap.memory_enforcement() == process_cap.cpu_enforcement() == "cgroup2"
