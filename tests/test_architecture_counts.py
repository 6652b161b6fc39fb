"""docs/architecture.md's before/after table is what scripts/architecture_counts.py prints of
the committed records, never typed by hand."""

from __future__ import annotations

import json
import re
import runpy

from conftest import SRC

REPO = SRC.parent
COUNTS = REPO / "docs" / "architecture-counts"


def test_the_docs_table_is_the_scripts_rendering_of_the_records():
    script = runpy.run_path(str(REPO / "scripts" / "architecture_counts.py"))
    before, after = (json.loads((COUNTS / f"{n}.json").read_text()) for n in ("before", "after"))
    doc = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- counts:begin -->\n(.*?)\n<!-- counts:end -->", doc, re.S)
    assert block is not None, "docs/architecture.md has no counts block"
    assert block.group(1) == script["before_after_table"](before, after), (
        "docs/architecture.md's counts differ from the records: rerun "
        "python scripts/architecture_counts.py --table docs/architecture-counts/before.json "
        "docs/architecture-counts/after.json"
    )


def test_the_table_reads_every_count_of_a_record():
    script = runpy.run_path(str(REPO / "scripts" / "architecture_counts.py"))
    after = json.loads((COUNTS / "after.json").read_text())
    table = script["before_after_table"](after, after)
    assert f"{after['src']['lines']:,} in {after['src']['files']} files" in table
    e = after["eval"]
    assert f"| {e['stops']} / {e['files']} / {e['climbs']} |" in table
    arms = after["hand_written_lists"]["arm"]
    assert f"| {len(arms['files'])} ({arms['lists']} lists) |" in table
