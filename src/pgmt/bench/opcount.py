"""How many torch ops an env step dispatches, by segment and by the pgmt function that issued them.

On CUDA the env's own work is ~1,100 tiny kernels per step at 8192 worlds, each bounded by
launch latency rather than by its rows (`benchmarks/RESULTS.md`). So the number of ops is the
figure to cut, and it can be counted without a GPU. Run the CPU env on its CUDA code path
(``env.sync_free = True``: masks over all envs, `bench env --sync-free`) and count the ops it
dispatches. An op here is an aten call that is neither a view nor a bare allocation: on CUDA
each launches one kernel or more. CUDA graph replays dispatch nothing, so on CUDA count with the
graphs off.
"""

from __future__ import annotations

import contextlib
import sys
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

from torch.utils._python_dispatch import TorchDispatchMode

import pgmt

PACKAGE_DIR = str(Path(pgmt.__file__).parent)
# allocations and metadata: no kernel (views are told apart by their schema)
NO_KERNEL = frozenset(
    ("empty", "empty_strided", "empty_like", "new_empty", "new_empty_strided", "lift_fresh",
     "sym_size", "sym_stride", "sym_numel", "sym_storage_offset", "is_same_size")
)  # fmt: skip
# the env's sync-free step: its three segments around the physics and the sim reset, and the
# episode bookkeeping inside them (over all envs, by masks, on the sync-free path)
ENV_SEGMENTS = (
    ("pre", "_segment_pre"), ("post", "_segment_post"), ("observe", "_segment_observe"),
    ("post/record_finished", "_record_finished"), ("post/start_episodes", "_start_episodes"),
    ("observe/finish_episodes", "_finish_episodes"),
)  # fmt: skip
SIM_SEGMENTS = (("sim.step", "step"), ("sim.reset", "reset"))
COMPILED = "compiled:"  # the label prefix of `env.compile`'s parts, counted eagerly


class OpCounter(TorchDispatchMode):
    """Counts dispatched ops by (segment, source): ``segment`` is the label of the innermost
    method wrapped by `labelled` that is running (``"other"`` outside them all), ``source``
    the innermost calling function in a file under ``root`` (``module.function``, or ``"?"``
    if none)."""

    def __init__(self, root: str = PACKAGE_DIR) -> None:
        super().__init__()
        self.root = str(root)
        self.segment = "other"
        self.counts: Counter[tuple[str, str]] = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if not func.is_view and func._schema.name.split("::")[-1] not in NO_KERNEL:
            self.counts[self.segment, self._source()] += 1
        return func(*args, **(kwargs or {}))

    def _source(self) -> str:
        frame = sys._getframe(2)
        while frame is not None:
            path = frame.f_code.co_filename
            if path.startswith(self.root) and path != __file__:
                rel = Path(path).relative_to(self.root).with_suffix("")
                return f"{'.'.join(rel.parts)}.{frame.f_code.co_name}"
            frame = frame.f_back
        return "?"

    def label_call(self, label: str, fn: Callable) -> Callable:
        """``fn`` with the ops it dispatches labelled ``label``."""

        def run(*args, **kwargs):
            outer, self.segment = self.segment, label
            try:
                return fn(*args, **kwargs)
            finally:
                self.segment = outer

        return run

    @contextlib.contextmanager
    def labelled(self, obj: object, methods: tuple[tuple[str, str], ...]) -> Iterator[None]:
        """Label the ops of ``obj``'s methods (``(label, method name)``) while inside."""
        present = [(label, name) for label, name in methods if hasattr(obj, name)]
        for label, name in present:  # instance attributes shadow the methods
            setattr(obj, name, self.label_call(label, getattr(obj, name)))
        try:
            yield
        finally:
            for _, name in present:
                delattr(obj, name)


def count_ops(step: Callable[[], None], steps: int, counter: OpCounter) -> dict[str, object]:
    """Run ``step()`` ``steps`` times under ``counter``; per-step totals by segment and source."""
    if steps < 1:
        raise ValueError(f"steps={steps} must be >= 1")
    counter.counts.clear()
    with counter:
        for _ in range(steps):
            step()
    by_segment: Counter[str] = Counter()
    by_source: Counter[str] = Counter()
    outside: Counter[str] = Counter()  # sources of the ops outside `compiled:` labels
    for (segment, source), n in counter.counts.items():
        by_segment[segment] += n
        by_source[source] += n
        if not segment.startswith(COMPILED):
            outside[source] += n
    summary = {
        "steps": steps,
        "ops_per_step": sum(by_segment.values()) / steps,
        "by_segment": {k: v / steps for k, v in by_segment.most_common()},
        "by_source": {k: v / steps for k, v in by_source.most_common()},
    }
    if any(k.startswith(COMPILED) for k in by_segment):
        summary["by_source_outside_compiled"] = {k: v / steps for k, v in outside.most_common()}
    return summary


def count_env_ops(env, steps: int) -> dict[str, object]:
    """`count_ops` over ``steps`` env steps (`pgmt.bench.env.zero_action_stepper`, after one
    uncounted step), the sync-free path's segments and the sim's step and reset labelled.

    With ``env.cfg.compile`` the parts it compiles run eagerly for the count, each labelled
    ``compiled:NAME``: the ops under the other labels are those the compiled step still
    launches one by one. (Compiled kernels dispatch no aten op, so they cannot be counted.)"""
    from pgmt.bench.env import zero_action_stepper

    counter = OpCounter()
    compiled = env._compiled
    if env.cfg.compile:
        env._compiled = {name: counter.label_call(f"{COMPILED}{name}", f)
                         for name, f in env._part_functions().items()}  # fmt: skip
    try:
        step = zero_action_stepper(env)
        step()  # anything lazy (compilation, capture) happens before the count
        with counter.labelled(env, ENV_SEGMENTS), counter.labelled(env.sim, SIM_SEGMENTS):
            return count_ops(step, steps, counter)
    finally:
        env._compiled = compiled


def format_op_count(summary: dict[str, object], top: int = 15) -> str:
    """The totals, the segments and the ``top`` sources (and those outside the compiled
    parts, where counted) as Markdown tables."""
    lines = [f"ops per step: {summary['ops_per_step']:,.1f} (over {summary['steps']} steps)", ""]
    lines += ["| segment | ops/step |", "|---|---|"]
    lines += [f"| {k} | {v:,.1f} |" for k, v in summary["by_segment"].items()]
    lines += ["", "| issued by | ops/step |", "|---|---|"]
    sources = list(summary["by_source"].items())[:top]
    lines += [f"| `{k}` | {v:,.1f} |" for k, v in sources]
    if "by_source_outside_compiled" in summary:
        lines += ["", "| issued outside the compiled parts | ops/step |", "|---|---|"]
        sources = list(summary["by_source_outside_compiled"].items())[:top]
        lines += [f"| `{k}` | {v:,.1f} |" for k, v in sources]
    return "\n".join(lines) + "\n"
