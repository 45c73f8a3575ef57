"""Reading a lab's logs: both formats, any order across clocks, and every bad file refused
with one line naming it (and the line), a non-zero exit and no bag left behind."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from lab_helpers import import_in_process, run_import

from huygens_ros.lab import logs

P1, P2 = 1.4003, 1.3998


def rows(n: int = 40) -> list[tuple[float, int]]:
    out = [(0.01 + i * P1, 1) for i in range(n)] + [(0.83 + i * P2, 2) for i in range(n)]
    return sorted(out)


def csv(path: Path, body: list[str], header: str = "time,clock") -> Path:
    path.write_text("\n".join([header, *body]) + "\n")
    return path


def good_lines(n: int = 40, style: str = "clock_{}") -> list[str]:
    return [f"{t:.6f},{style.format(k)}" for t, k in rows(n)]


def test_csv_with_comments_both_clock_styles_and_any_order_across_clocks(tmp_path: Path) -> None:
    r = rows()
    body = ["# run 3, board B", ""]
    # clock_2 first, then clock_1: the clocks need not be interleaved
    body += [f"{t:.6f},{k}  # chan {k}" for t, k in r if k == 2]
    body += [f"{t:.6f},clock_{k}" for t, k in r if k == 1]
    rec = logs.read([csv(tmp_path / "a.csv", body, header="# lab log\ntime, clock")])
    assert rec.clocks == 2
    assert rec.times[1] == pytest.approx([t for t, k in r if k == 1], abs=1e-12)
    assert rec.times[2] == pytest.approx([t for t, k in r if k == 2], abs=1e-12)
    (src,) = rec.sources
    assert src.format == logs.CSV and src.crossings == 80
    assert src.comments == ["lab log", "run 3, board B"]


def test_windows_line_ends_and_a_byte_order_mark(tmp_path: Path) -> None:
    f = tmp_path / "excel.csv"
    f.write_bytes(b"\xef\xbb\xbf" + "\r\n".join(["time,clock", *good_lines()]).encode() + b"\r\n")
    rec = logs.read([f])
    assert rec.times[1][:2] == [0.01, 0.01 + P1] and len(rec.times[2]) == 40


def test_columns_in_any_order_and_extra_columns(tmp_path: Path) -> None:
    body = [f"{k},x,{t:.6f}" for t, k in rows()]
    rec = logs.read([csv(tmp_path / "a.csv", body, header="clock,note,time")])
    assert rec.times[2][0] == pytest.approx(0.83)


def test_one_file_of_times_per_clock(tmp_path: Path) -> None:
    r = rows()
    files = []
    for k in (1, 2):
        f = tmp_path / f"gate{k}.txt"
        f.write_text(f"# gate {k}\n" + "\n".join(f"{t:.6f}" for t, c in r if c == k) + "\n")
        files.append(f)
    rec = logs.read(files)
    assert rec.times[1][1] == pytest.approx(0.01 + P1)
    assert rec.times[2][1] == pytest.approx(0.83 + P2)
    assert [s.format for s in rec.sources] == [logs.TIMES, logs.TIMES]
    assert rec.files == {1: [str(files[0])], 2: [str(files[1])]}


def test_a_clock_split_over_files_is_merged_in_time_order(tmp_path: Path) -> None:
    lines = good_lines()
    a = csv(tmp_path / "day2.csv", lines[40:])
    b = csv(tmp_path / "day1.csv", lines[:40])
    rec = logs.read([a, b])
    assert rec.times[1] == sorted(rec.times[1]) and len(rec.times[1]) == 40


def bad_cases(tmp_path: Path) -> dict[str, tuple[list[Path], str]]:
    """name -> (files, words the one error line must hold)."""
    d = tmp_path
    good = good_lines()
    text = d / "text.csv"
    text.write_text("time,clock\n" + "\n".join(good[:5]) + "\n1.2x,clock_1\n")
    ragged = csv(d / "ragged.csv", [*good[:3], "4.2,clock_1,7"])
    (d / "empty.csv").write_bytes(b"")
    (d / "blank.csv").write_text("\n\n  \n")
    (d / "comments.csv").write_text("# nothing\n# yet\n")
    (d / "binary.csv").write_bytes(b"time,clock\n1.0,1\n\x00\x01\x02\xff")
    (d / "latin1.csv").write_bytes(b"time,clock\n# caf\xe9\n1.0,1\n")
    (d / "adir").mkdir()
    fifo = d / "fifo.csv"
    os.mkfifo(fifo)
    huge = d / "huge.csv"
    with open(huge, "wb") as fh:  # sparse: no disk used
        fh.truncate(logs.MAX_BYTES + 1)
    times1 = d / "t1.txt"
    times1.write_text("\n".join(f"{i * P1:.6f}" for i in range(40)) + "\n")
    return {
        "no header": ([csv(d / "nohead.csv", good[1:], header=good[0])],
                      "nohead.csv:1: no header"),
        "text in a time": ([text], "text.csv:7: time '1.2x' is not a number"),
        "negative time": ([csv(d / "neg.csv", [*good[:3], "-0.5,clock_2"])],
                          "neg.csv:5: time '-0.5' is negative"),
        "nan": ([csv(d / "nan.csv", [*good[:2], "nan,1"])], "nan.csv:4: time 'nan' is not"),
        "inf": ([csv(d / "inf.csv", [*good[:2], "inf,1"])], "inf.csv:4: time 'inf' is not"),
        "overflow": ([csv(d / "big.csv", [*good[:2], "1e999,1"])], "big.csv:4: time '1e999' is "
                                                                   "not finite"),
        "too late": ([csv(d / "late.csv", [*good[:2], "1e10,1"])], "late.csv:4: time '1e10' is "
                                                                  "beyond"),
        "underscore": ([csv(d / "us.csv", [*good[:2], "1_000,1"])], "us.csv:4: time '1_000'"),
        "clock 0": ([csv(d / "c0.csv", [*good[:2], "5.0,clock_0"])], "c0.csv:4: clock 'clock_0'"),
        "clock text": ([csv(d / "cx.csv", [*good[:2], "5.0,left"])], "cx.csv:4: clock 'left'"),
        "ragged row": ([ragged], "ragged.csv:5: 3 fields where the header has 2"),
        "time goes back": ([csv(d / "back.csv", [*good[:6], good[1]])],
                           "back.csv:8: time 0.83 goes back"),
        "empty file": ([d / "empty.csv"], "empty.csv: is empty"),
        "blank file": ([d / "blank.csv"], "blank.csv: is empty"),
        "only comments": ([d / "comments.csv"], "comments.csv: holds no crossings"),
        "header only": ([csv(d / "head.csv", ["# none"])], "head.csv: holds no crossings"),
        "not text": ([d / "binary.csv"], "binary.csv:3: not a text file"),
        "not utf-8": ([d / "latin1.csv"], "latin1.csv:2: not a text file (not UTF-8)"),
        "directory": ([d / "adir"], "adir: is a directory"),
        "fifo": ([fifo], "fifo.csv: is not a regular file"),
        "huge": ([huge], "huge.csv: 268435457 bytes is more than"),
        "missing": ([d / "nope.csv"], "nope.csv: no such file"),
        "one clock": ([csv(d / "one.csv", [ln for ln in good if ln.endswith("_1")])],
                      "one.csv: only clock_1 has crossings"),
        "clock numbers skip": ([csv(d / "skip.csv", [ln.replace("_2", "_3") for ln in good])],
                               "skip.csv: clock_2 has no crossings"),
        "too few crossings": ([csv(d / "few.csv", good_lines(5))],
                              "few.csv: clock_1 has 5 crossings; at least 20"),
        "same file twice": ([times1, times1], "t1.txt: given twice"),
        "mixed formats": ([times1, csv(d / "m.csv", good)], "m.csv: mixes formats"),
        # a stuck channel repeating one stamp
        "no steady period": ([csv(d / "stuck.csv", ["5.0,1"] * 30 + good[1::2])],
                             "stuck.csv: clock_1's crossings show no steady period"),
    }



@pytest.mark.parametrize("case", [
    "no header", "text in a time", "negative time", "nan", "inf", "overflow", "too late",
    "underscore",
    "clock 0", "clock text", "ragged row", "time goes back", "empty file", "blank file",
    "only comments", "header only", "not text", "not utf-8", "directory", "fifo", "huge",
    "missing",
    "one clock", "clock numbers skip", "too few crossings", "same file twice",
    "mixed formats", "no steady period",
])
def test_a_bad_file_gives_one_line_and_no_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    files, words = bad_cases(tmp_path)[case]
    out = tmp_path / "out" / "bag"
    before = sorted(p.name for p in tmp_path.iterdir())
    code, stdout, stderr = import_in_process(capsys, *files, "--out", out)
    assert code == 1
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("huygens-rig import: error: ") and words in lines[0], lines[0]
    assert "Traceback" not in stderr and stdout == ""
    assert not out.exists()
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_fifo_never_blocks_the_command(tmp_path: Path) -> None:
    fifo = tmp_path / "gate.csv"
    os.mkfifo(fifo)
    code, _, err = run_import(fifo, "--out", tmp_path / "bag")
    assert code == 1 and "is not a regular file" in err and len(err.splitlines()) == 1


def test_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = csv(tmp_path / "a.csv", good_lines())
    assert import_in_process(capsys, f)[0] == 2  # no --out
    assert import_in_process(capsys, f, "--out", tmp_path / "b", "--max-gap", "0")[0] == 2
    assert import_in_process(capsys, "--out", tmp_path / "b")[0] == 2  # no file
    assert not (tmp_path / "b").exists()
