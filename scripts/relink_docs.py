#!/usr/bin/env python3
"""Rewrites every reference to the project's MODEL.md / INTERFACE.md in src/**/*.rs into
a reference to the documentation that ships with the crate (docs/, included as
wmps::doc::{model, formats, guide}).

- In the library's doc comments (`///`, `//!`): intra-doc links,
  `MODEL.md, "Space resection"` -> `[the model, "Space resection"](crate::doc::model#space-resection)`,
  a bare `MODEL.md` -> `[the model](crate::doc::model#<the file's section>)`, the same for
  INTERFACE.md -> crate::doc::formats.
- Inside fenced code blocks of doc comments, in plain `//` comments, and everywhere in
  src/bin/ (the binary's `///` are its --help text, and `crate::` there is the binary):
  the shipped file's path, `docs/model.md` / `docs/formats.md`, with the section titles
  mapped to the new headings.

Idempotent (a second run changes nothing). Run from the crate root, then check with
`RUSTDOCFLAGS="-D warnings" cargo doc --no-deps`:

    python3 scripts/relink_docs.py [--check]

--check prints what would change and exits 1 if anything would.
"""

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SRC = ROOT / "src"

# The sections of MODEL.md / INTERFACE.md (as cited in the sources, by the start of their
# title) -> (the heading in docs/, its rustdoc anchor).
MODEL_SECTIONS = [
    ("Frames and rotations", "Frames and rotations", "frames-and-rotations"),
    ("Two-axis inclinometer", "Two-axis inclinometer", "two-axis-inclinometer"),
    ("Rotary-laser transmitter", "Rotary-laser transmitter", "rotary-laser-transmitter"),
    ("A second transmitter model", "Lighthouse v2 base station", "lighthouse-v2-base-station"),
    ("A second tilt sensor", "Three-axis accelerometer", "three-axis-accelerometer"),
    ("Reference receivers", "Reference receivers and the whole pose",
     "reference-receivers-and-the-whole-pose"),
    ("Network orientation", "Network orientation", "network-orientation"),
    ("Horizontal reference frame", "Horizontal reference frame", "horizontal-reference-frame"),
    ("Space resection", "Space resection", "space-resection"),
    ("Rotation between transmitter and inclinometer",
     "Rotation between transmitter and inclinometer",
     "rotation-between-transmitter-and-inclinometer"),
    ("Compensation", "Compensation", "compensation"),
    ("Monte Carlo", "Monte Carlo", "monte-carlo"),
]
FORMAT_SECTIONS = [
    ("Calibration dataset", "Calibration dataset", "calibration-dataset"),
    ("Other models", "Other models", "other-models"),
    ("Errors", "Errors", "errors"),
    ("`wmps calibrate`", "Calibration output", "calibration-output"),
    ("`wmps compensate`", "Readings stream", "readings-stream"),
    ("`wmps simulate --truth`", "Simulation truth", "simulation-truth"),
    ("`wmps simulate`", "Simulation truth", "simulation-truth"),
    ("`wmps montecarlo`", "Monte Carlo table", "monte-carlo-table"),
]

# A bare reference links to the section the file is about (first match by path prefix).
MODEL_DEFAULT = [
    ("frames/horizontal.rs", "horizontal-reference-frame"),
    ("frames/", "frames-and-rotations"),
    ("lsq/", "frames-and-rotations"),
    ("sensors/inclinometer.rs", "two-axis-inclinometer"),
    ("sensors/transmitter.rs", "rotary-laser-transmitter"),
    ("sensors/sweep.rs", "rotary-laser-transmitter"),
    ("sensors/lighthouse.rs", "lighthouse-v2-base-station"),
    ("sensors/accelerometer.rs", "three-axis-accelerometer"),
    ("network/resection", "space-resection"),
    ("network/positioning.rs", "reference-receivers-and-the-whole-pose"),
    ("calibration/", "rotation-between-transmitter-and-inclinometer"),
    ("compensation/", "compensation"),
    ("sim/montecarlo.rs", "monte-carlo"),
]
FORMAT_DEFAULT = [
    ("io/dataset.rs", "calibration-dataset"),
    ("calibration/data.rs", "calibration-dataset"),
    ("io/calibration.rs", "calibration-output"),
    ("io/truth.rs", "simulation-truth"),
    ("io/readings.rs", "readings-stream"),
    ("io/atomic.rs", "errors"),
    ("sim/montecarlo.rs", "monte-carlo-table"),
]

FILES = {
    "MODEL": ("`doc::model`", "crate::doc::model", "docs/model.md", MODEL_SECTIONS, MODEL_DEFAULT),
    "INTERFACE": ("`doc::formats`", "crate::doc::formats", "docs/formats.md", FORMAT_SECTIONS,
                  FORMAT_DEFAULT),
}

WS = r"[ \t]*\n?[ \t]*"  # whitespace that may hold one line break of the joined block


def flex(title):
    """A regex for `title` whose spaces may be a line break."""
    return r"\s+".join(re.escape(w) for w in title.split(" "))


START, BREAK = "\x01", "\x00"


def place_breaks(text):
    """A replacement that swallowed a line break (a title cut over two lines) is marked
    START…BREAK: put the break back before it, at the last space of its line (or after it
    when there is none), so that the comment keeps its number of lines."""
    while START in text:
        pos = text.index(START)
        end = pos + 1
        while end < len(text) and text[end] != BREAK and text[end] != START:
            end += 1
        breaks = 0
        while end + breaks < len(text) and text[end + breaks] == BREAK:
            breaks += 1
        body = text[pos + 1:end]
        if breaks == 0:
            text = text[:pos] + body + text[end:]
            continue
        line_start = text.rfind("\n", 0, pos) + 1
        space = text.rfind(" ", line_start + 1, pos)
        if space > line_start:
            head = text[:space] + "\n" + text[space:pos]
            text = head + body + "\n " * (breaks - 1) + text[end + breaks:]
        else:
            text = text[:pos] + body + "\n " * breaks + text[end + breaks:]
    return text


def default_anchor(rel, table):
    for prefix, anchor in table:
        if rel.startswith(prefix):
            return anchor
    return None


def relink_doc_text(text, rel):
    """Doc-comment markdown (outside code fences) -> intra-doc links."""
    for key, (name, path, _, sections, defaults) in FILES.items():
        fname = re.escape(key) + r"\.md"
        # 1. A cited section: MODEL.md, "Title…"  /  MODEL.md "Title…"  /  INTERFACE.md, `cmd`
        for cited, heading, anchor in sections:
            if cited.startswith("`"):
                pat = r"`?" + fname + r"`?(," + WS + r"|\s+)(" + flex(cited) + r")"
            else:
                # the quoted title may be cut short or run on ("A second tilt sensor: the
                # three-axis accelerometer"): take the whole quotation.
                pat = r"`?" + fname + r"`?(," + WS + r"|\s+)(\"" + flex(cited) + r"[^\"]*\")"

            def rep(m, anchor=anchor, heading=heading, quoted=not cited.startswith("`")):
                # the new heading as link text; a line break of the old text after it
                breaks = m.group(0).count("\n")
                title = f'"{heading}"' if quoted else m.group(2).replace("\n", " ")
                title = re.sub(r"\s+", " ", title)
                return START + f"[{name}, {title}]({path}#{anchor})" + BREAK * breaks

            text = re.sub(pat, rep, text)
        # A second section cited after the first: MODEL.md "A", "B"
        for cited, heading, anchor in sections:
            if cited.startswith("`"):
                continue
            pat = (r"(\]\(" + re.escape(path) + r"#[a-z0-9-]+\)" + BREAK + r"*),(\s+)\""
                   + flex(cited) + r"[^\"]*\"")
            text = re.sub(
                pat,
                lambda m, h=heading, a=anchor: m.group(1) + BREAK * m.group(0).count("\n")
                + ", " + f'[{name}, "{h}"]({path}#{a})',
                text,
            )
        # 2. A bare reference.
        anchor = default_anchor(rel, defaults)
        target = f"{path}#{anchor}" if anchor else path
        text = re.sub(r"`?" + fname + r"`?", f"[{name}]({target})", text)
    return place_breaks(text)


def plain_text(text):
    """Comments, code blocks and the binary: the shipped file's path and its headings."""
    for key, (_, _, file, sections, _) in FILES.items():
        fname = re.escape(key) + r"\.md"
        for cited, heading, _anchor in sections:
            if cited.startswith("`"):
                continue
            pat = r"(" + fname + r"(?:," + WS + r"|\s+))(\"" + flex(cited) + r"[^\"]*\")"
            text = re.sub(
                pat,
                lambda m, h=heading: START + m.group(1).replace("\n", " ") + f'"{h}"'
                + BREAK * m.group(0).count("\n"),
                text,
            )
        text = re.sub(fname, file, text)
    return place_breaks(text)


COMMENT = re.compile(r"^(\s*)(//[/!]?)(.*)$")


def relink_file(path):
    rel = path.relative_to(SRC).as_posix()
    in_bin = rel.startswith("bin/")
    lines = path.read_text().split("\n")
    out = []
    i = 0
    while i < len(lines):
        m = COMMENT.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        indent, prefix = m.group(1), m.group(2)
        # a block: consecutive comment lines of the same kind and indentation
        block = []
        while i < len(lines):
            m2 = COMMENT.match(lines[i])
            if not m2 or m2.group(1) != indent or m2.group(2) != prefix:
                break
            block.append(m2.group(3))
            i += 1
        if prefix == "//" or in_bin:
            new = plain_text("\n".join(block)).split("\n")
        else:
            # split at code fences: inside them, plain text
            new, chunk, fenced = [], [], False

            def flush():
                if chunk:
                    t = "\n".join(chunk)
                    new.extend((plain_text(t) if fenced else relink_doc_text(t, rel)).split("\n"))
                    chunk.clear()

            for content in block:
                if content.strip().startswith("```"):
                    flush()
                    new.append(content)
                    fenced = not fenced
                else:
                    chunk.append(content)
            flush()
        assert len(new) == len(block), path
        out.extend(indent + prefix + c for c in new)
    return "\n".join(out)


def main():
    check = "--check" in sys.argv[1:]
    changed = []
    for path in sorted(SRC.rglob("*.rs")):
        old = path.read_text()
        new = relink_file(path)
        if new != old:
            changed.append(path.relative_to(ROOT).as_posix())
            if not check:
                path.write_text(new)
    left = [
        f"{p.relative_to(ROOT)}:{n}: {line.strip()}"
        for p in sorted(SRC.rglob("*.rs"))
        for n, line in enumerate(p.read_text().split("\n"), 1)
        if re.search(r"\b(MODEL|INTERFACE)\.md", line)
    ]
    for c in changed:
        print(("would change " if check else "relinked ") + c)
    if not check and left:
        print("references left (not in comments):", *left, sep="\n  ")
        return 1
    return 1 if (check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
