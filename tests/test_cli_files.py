"""Files written atomically (robustpi._files) and the writers that use it.

Claims: a completed write replaces the target whole; a write that fails or is interrupted
leaves the target as it was and no temporary file; a symlink at the target is replaced,
never followed; new files get the usual permissions; the report, figure and design.toml
writers of the CLI go through the helper (checked by making the helper fail: no half file).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from robustpi import _files


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_write_replaces_whole_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "report.md"
    target.write_text("old content, longer than the new one\n")
    _files.write_text(target, "new\n")
    assert target.read_text() == "new\n"
    assert _listing(tmp_path) == ["report.md"]


def test_interrupted_write_leaves_the_target_unchanged(tmp_path):
    target = tmp_path / "design.toml"
    target.write_text("kp = 1\n")
    for exc in (RuntimeError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), _files.atomic_path(target) as tmp:
            tmp.write_text("kp = 2 and half a fi")
            raise exc
        assert target.read_text() == "kp = 1\n"
        assert _listing(tmp_path) == ["design.toml"]


def test_unencodable_text_leaves_no_file(tmp_path):
    with pytest.raises(UnicodeEncodeError):
        _files.write_text(tmp_path / "a.txt", "\udcff", encoding="ascii")
    assert _listing(tmp_path) == []


def test_symlink_at_the_target_is_replaced_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    link = tmp_path / "report.html"
    link.symlink_to(victim)
    _files.write_text(link, "<html></html>\n")
    assert victim.read_text() == "precious\n"
    assert not link.is_symlink() and link.read_text() == "<html></html>\n"


def test_dangling_symlink_is_replaced_without_creating_its_target(tmp_path):
    link = tmp_path / "out.png"
    link.symlink_to(tmp_path / "elsewhere" / "x.png")
    _files.write_bytes(link, b"png")
    assert not link.is_symlink() and link.read_bytes() == b"png"
    assert not (tmp_path / "elsewhere").exists()


def test_target_name_at_the_length_limit(tmp_path):
    target = tmp_path / ("n" * 250 + ".html")  # 255 bytes, the usual limit
    _files.write_text(target, "x")
    assert _listing(tmp_path) == [target.name]


def test_new_file_gets_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        path = _files.write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o640


def test_folder_target_and_missing_folder_raise_oserror(tmp_path):
    with pytest.raises(IsADirectoryError):
        _files.write_text(tmp_path, "x")
    with pytest.raises(FileNotFoundError):
        _files.write_text(tmp_path / "missing" / "a.txt", "x")


def test_save_figure_writes_the_suffix_format(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    png = _files.save_figure(fig, tmp_path / "f.png", dpi=40)
    svg = _files.save_figure(fig, tmp_path / "f.svg")
    plt.close(fig)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:400]
    assert _listing(tmp_path) == ["f.png", "f.svg"]


def test_remove_temporaries_of_given_or_dead_processes_only(tmp_path):
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "sub").mkdir()
    given = tmp_path / "sub" / ".comparison.md.4242.deadbeef.tmp.md"
    of_dead = tmp_path / f".report.md.{dead.pid}.deadbeef.tmp.md"
    of_live = tmp_path / f".report.html.{os.getpid()}.0badcafe.tmp.html"
    unrelated = tmp_path / ".hidden.but.not.ours"
    for p in (given, of_dead, of_live, unrelated):
        p.write_text("half")
    assert _files.remove_temporaries(tmp_path, pids=[4242]) == [given]
    assert of_dead.exists() and of_live.exists()
    assert _files.remove_temporaries(tmp_path) == [of_dead]
    assert of_live.exists() and unrelated.exists()


def test_design_report_writers_are_atomic(tmp_path, monkeypatch):
    """A write that fails midway (the helper's replace step) leaves no report, figure or
    design.toml, whole or half, and no temporary file: every writer uses the helper."""
    import robustpi.design as rd

    spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
                         requirements={"rbar": 0.5, "ybar": 0.01},
                         verify={"t_final": 2.0, "n_points": 101, "samples": 2})
    d = rd.design(spec)
    verification = d.verify(progress=False)

    def broken(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_files.os, "replace", broken)
    with pytest.raises(OSError, match="No space"):
        d.report(tmp_path, verification=verification)
    assert _listing(tmp_path) == []
    monkeypatch.undo()
    outcome = d.report(tmp_path, verification=verification)
    names = _listing(tmp_path)
    assert {outcome.markdown.name, outcome.html.name, outcome.saved.name} <= set(names)
    assert not [n for n in names if n.startswith(".")]
