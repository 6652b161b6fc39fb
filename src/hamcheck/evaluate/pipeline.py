"""The pipeline behind ``hamcheck eval``: :func:`run` makes a run folder from a
:class:`~hamcheck.evaluate.plan.Plan`, :func:`rebuild` remakes its summary and figures from its
files."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hamcheck import registry
from hamcheck.errors import InputError
from hamcheck.evaluate import runs
from hamcheck.evaluate.calls import Call, shard_calls
from hamcheck.evaluate.config import REFERENCE, is_seen
from hamcheck.evaluate.measure import batch_metrics
from hamcheck.evaluate.plan import Plan
from hamcheck.evaluate.results import (
    Group,
    MetricsWriter,
    group_rows,
    keep_samples,
    prepare_out,
    save_samples,
    write_json,
)
from hamcheck.evaluate.run_folder import read_run_folder
from hamcheck.evaluate.seeds import request_seed
from hamcheck.evaluate.summary import summarize, unknown_metrics
from hamcheck.files import check_writable_folder, jsonable

#: Files of an earlier run that a new one removes before it starts (figures by pattern too).
STALE_OUTPUTS = ("results.json", "latency.png", "report.html")
STALE_PATTERNS = ("boxplots-*.png", "trajectories-*.png", "*-sweep.png")


def _bar(enabled: bool, total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="call", disable=not enabled, dynamic_ncols=True,
                leave=False)  # fmt: skip


@dataclass
class _Folder:
    """A run folder opened for writing: the groups it holds already and the kept samples."""

    out: Path
    resuming: bool
    done: set[tuple[str, str, int, int]]
    samples: dict[str, np.ndarray]


def _open_folder(out: Path, resolved: dict[str, Any], resume: bool, n: int,
                 columns: Sequence[str]) -> _Folder:  # fmt: skip
    """Check a resumed folder is the same run and keep its finished groups; write
    config.json; remove what an earlier run left that this one will remake."""
    done: set[tuple[str, str, int, int]] = set()
    samples: dict[str, np.ndarray] = {}
    resuming = resume and (out / "metrics.csv").is_file()
    if resuming:
        runs.check_same_run(out, json.loads(json.dumps(jsonable(resolved))))
        try:  # every row read, checked and verified before any work
            read = read_run_folder(out)
        except InputError as exc:
            raise InputError(f"--resume: {exc}") from None
        done = runs.finished_groups(read, n, columns)
        # Its checksums are of the file before the rewrite: gone first, so no kill between
        # the two leaves a results.json that disagrees with metrics.csv.
        (out / "results.json").unlink(missing_ok=True)
        runs.keep_finished(read, done, columns)
        samples = runs.load_samples(out / "samples.npz")
    write_json(out / "config.json", resolved)
    # latency.json: the copy an earlier hamcheck left for its figure; a new run's latency is
    # in its record, and a resumed one keeps what it had.
    for name in STALE_OUTPUTS if resuming else [*STALE_OUTPUTS, "samples.npz", "latency.json"]:
        (out / name).unlink(missing_ok=True)  # a previous run's outputs must not linger
    for pattern in STALE_PATTERNS:
        for path in out.glob(pattern):
            path.unlink()
    return _Folder(out, resuming, done, samples)


def _pending(calls: list[Call], done: set) -> dict[tuple[int, str], list[tuple[Call, list[int]]]]:
    """This shard's ``calls`` still to make, by test set (seed, policy), with the lengths each
    still has to score."""
    todo_by_set: dict[tuple[int, str], list[tuple[Call, list[int]]]] = {}
    for call in calls:
        todo = [x for x in call.windows if (call.method, call.policy, x, call.seed) not in done]
        if todo:
            todo_by_set.setdefault((call.seed, call.policy), []).append((call, todo))
    return todo_by_set


class _Scorer:
    """Makes one call and writes the groups it fills."""

    def __init__(self, plan: Plan, folder: _Folder, writer: MetricsWriter, scales: Any,
                 on_group: Callable[[int], None] | None) -> None:  # fmt: skip
        from hamcheck.oracles import PinocchioHamiltonian

        self.plan, self.folder, self.writer, self.on_group = plan, folder, writer, on_group
        self.scales = scales
        self.oracle = PinocchioHamiltonian(plan.arm)
        self.hnn = None if plan.hnn is None else plan.hnn.hamiltonian  # the HamRes judge
        self.methods = {m.label: m for m in plan.methods}
        self.groups_done = 0
        #: One line per warning a metric raised, naming its group: results.json's ``notes``.
        self.notes: list[str] = []

    def call(self, test: Any, seed: int, policy: str, call: Call, windows: list[int]) -> None:
        from hamcheck.types import SampleRequest, check_answer

        plan, c = self.plan, self.plan.config
        method = self.methods[call.method]
        ref_full = test.window(call.length)
        request = SampleRequest(
            arm=plan.arm, q0=test.q[:, 0], p0=test.p[:, 0], tau=ref_full.tau,
            dt=test.dt, seed=request_seed(seed, policy, call.length),
        )  # fmt: skip
        names = [("generators", method.generator), ("guidance", method.guidance)]
        reference = method.role == REFERENCE
        t0 = time.perf_counter()
        if reference:  # the test trajectories themselves: nothing to generate
            generated = ref_full
        else:
            with registry.plugin_errors("sample()", *names):
                generated = plan.generators[method.generator].sample(
                    request, plan.guidance_objects[method.label]
                )
        call_seconds = time.perf_counter() - t0
        generated = check_answer(request, generated, generator=method.generator, coerce=True)
        max_len = plan.lengths[-1]
        for length in windows:
            pred, ref = generated.window(length), ref_full.window(length)
            values, notes = batch_metrics(pred, ref, arm=plan.arm, oracle=self.oracle,
                                          scales=self.scales, hnn=self.hnn)  # fmt: skip
            group = Group(method, c.arm, policy, length, is_seen(length, c.seen_lengths), seed)
            where = f"{method.label}, {policy}, length {length}, seed {seed}"
            self.notes += [f"{where}: {note}" for note in notes]
            rows = group_rows(group, values, call_seconds, c.n, call.call_id)
            # The figures' samples come from the first seed, so every shard of a split run
            # keeps the same ones as the whole run. Saved before the group: a resumed run
            # finds the samples of every group metrics.csv holds. The reference row's are the
            # figures' MuJoCo line, kept with every other method's.
            keep = c.qualitative > 0 and seed == plan.seeds[0] and not reference
            if length == max_len and keep:
                samples = self.folder.samples
                keep_samples(samples, method.label, policy, pred, ref, c.qualitative)
                save_samples(self.folder.out, samples, compress=False)
            self.writer.write_group(rows)
            self.groups_done += 1
            if self.on_group is not None:
                self.on_group(self.groups_done)


def run(
    plan: Plan,
    out: str | os.PathLike,
    *,
    on_group: Callable[[int], None] | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run ``plan`` (``Plan(config)``: every input checked, everything loaded) into directory
    ``out``; returns the results dict (also results.json).

    ``out`` is checked here, once, before the test sets are made and before anything is
    written: an unwritable place, or a run there already unless ``resume`` (keep its finished
    groups, compute the rest; the same config only) or ``overwrite`` (start again) says
    otherwise, is one :class:`~hamcheck.errors.InputError`, and ``out`` is not created.
    ``on_group(k)`` is called after the k-th (method, policy, length) group this call writes
    to metrics.csv (tests use it to interrupt a run). A warning a metric raised is a line of
    the results' ``notes`` (present when there is one), naming its group and trajectories.
    """
    if not isinstance(plan, Plan):
        raise TypeError(f"run takes a Plan (Plan(config)), not {type(plan).__name__}")
    check_writable_folder(out)
    runs.check_out(Path(out), resume, overwrite)  # reads only: before the test sets are made
    plan.prepare()  # the test sets and scales: a refusal there writes nothing either
    out = prepare_out(out)
    c = plan.config
    scales = plan.robust_scales()
    resolved = plan.resolved(scales)
    folder = _open_folder(out, resolved, resume, c.n, plan.columns)
    writer = MetricsWriter(out / "metrics.csv", append=folder.resuming, columns=plan.columns)
    scorer = _Scorer(plan, folder, writer, scales.scales, on_group)
    started = time.perf_counter()
    try:
        pending = _pending(shard_calls(plan.calls(), plan.shard), folder.done)
        for (seed, policy), calls in pending.items():
            test = plan.test_set(seed, policy)
            where = policy if len(plan.seeds) == 1 else f"{policy} seed {seed}"
            bar = _bar(c.progress, len(calls), f"generate+score {where}")
            try:
                for call, windows in calls:
                    scorer.call(test, seed, policy, call, windows)
                    bar.update(1)
            finally:
                bar.close()
    finally:
        writer.close()
        if folder.samples:  # the run's last word on them, compressed (interrupted or not)
            save_samples(out, folder.samples)
    written = read_run_folder(out)
    rows = written.rows
    results = {
        **resolved,
        "wall_seconds": round(time.perf_counter() - started, 3),
        "n_rows": len(rows),
        "summary": summarize(rows, resolved["methods"]),
        "checksums": written.checksums(),
    }
    if folder.resuming:
        results["resumed_groups"] = len(folder.done)
    if scorer.notes:
        results["notes"] = list(dict.fromkeys(scorer.notes))
    write_json(out / "results.json", results)
    if c.figures:
        from hamcheck.report import figures

        results["figures"] = figures.write_all(out, rows, results)
        write_json(out / "results.json", results)
    return results


def rebuild(out: str | os.PathLike, *, figures: bool = True) -> dict[str, Any]:
    """Summary (and figures) of a run directory from its files, without recomputing anything."""
    out = Path(out)
    folder = read_run_folder(out)
    rows, meta = folder.rows, folder.meta
    remade = ("summary", "figures", "incomplete", "unknown_metrics", "checksums", "read_notes")
    results = {k: v for k, v in meta.items() if k not in remade}
    results["n_rows"] = len(rows)
    results["checksums"] = folder.checksums()  # of the rows read: later edits are caught
    if folder.notes:  # a torn last row left out: the command prints the note
        results["read_notes"] = folder.notes
    unknown = unknown_metrics(rows, meta)
    if unknown:  # a metric plugin's column, the plugin gone: summarised, and said so
        results["unknown_metrics"] = unknown
    incomplete = runs.completeness(rows, meta)
    pooled = None
    if incomplete is not None:
        results["incomplete"] = incomplete
        rows = runs.finished_rows(rows, incomplete["n"])
        pooled = incomplete["pooled_lengths"]
    results["summary"] = summarize(rows, meta.get("methods", []), pooled=pooled)
    if figures:
        from hamcheck.report import figures as fig

        results["figures"] = fig.write_all(out, rows, results)
    return results
