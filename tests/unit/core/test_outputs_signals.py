"""Two outputs of one command never name one file; a signal never leaves a ``.tmp.*`` file."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from bench.core.errors import OutputError
from bench.core.outputs import check_outputs


def test_two_outputs_naming_one_file_are_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(
        OutputError, match=r"^--csv x.csv and --json ./x.csv name the same file: give each output its own"
    ):
        check_outputs([("--csv", "x.csv"), ("--json", "./x.csv")], [])
    (tmp_path / "a.json").write_text("{}")
    os.link(tmp_path / "a.json", tmp_path / "b.json")  # a hard link: another name, the same file
    with pytest.raises(OutputError, match="name the same file"):
        check_outputs([("--json", "a.json"), ("--plot", "b.json")], [])
    check_outputs([("--json", "-"), ("--csv", "-"), ("--plot", None), ("--out", "y.csv")], [])  # stdout, none


def test_the_cli_refuses_two_outputs_naming_one_file(capsys, root, tmp_path):
    from bench.cli import main

    out = tmp_path / "same.csv"
    rc = main(["forces", str(root / "recordings/N.blf"), "--vehicle", "c30_electric", "--csv", str(out),
               "--json", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err == f"error: --csv {out} and --json {out} name the same file: give each output its own\n"
    assert not out.exists()


WRITER = textwrap.dedent(
    """
    import sys, time
    from bench.cli import main
    from bench.core import outputs

    def command(args):
        with outputs.open_output(sys.argv[1]) as fh:
            fh.write("half")
            fh.flush()
            print("writing", flush=True)
            time.sleep(30)
        return 0

    import bench.cli
    parser = bench.cli.build_parser
    def build(only=None):
        p = parser("record")
        p.set_defaults(func=command)
        return p
    bench.cli.build_parser = build
    sys.exit(main([]))
    """
)


@pytest.mark.parametrize("sig, rc", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_a_write_removes_the_temporary_file(tmp_path, sig, rc):
    out = tmp_path / "out.json"
    out.write_text("old")
    p = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline() == "writing\n"
        assert any(f.name.startswith(".tmp.") for f in tmp_path.iterdir())  # the write is under way
        p.send_signal(sig)
        _, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == rc, err
    assert "Traceback" not in err
    assert sorted(f.name for f in tmp_path.iterdir()) == ["out.json"] and out.read_text() == "old"
