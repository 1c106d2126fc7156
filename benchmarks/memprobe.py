"""Peak resident memory of one set-up + step, in a fresh interpreter (the ``memory`` case).

    python -m benchmarks.memprobe idle
    python -m benchmarks.memprobe hydro N THREADS
    python -m benchmarks.memprobe twofluid N THREADS

prints one JSON line ``{"peak_bytes": ..., "maxrss_bytes": ..., "n": ...}``. ``idle`` only
imports slabsph: the baseline to subtract.

``maxrss_bytes`` is ``resource.getrusage(RUSAGE_SELF).ru_maxrss`` (KiB on Linux). Linux keeps
that high-water mark across ``fork`` + ``execve``, so a probe started by a large parent (the
benchmark process itself, ~200 MiB) reports at least the parent's size. ``peak_bytes`` is
therefore ``VmHWM`` of ``/proc/self/status`` -- the peak resident set of this process's own
address space, which ``execve`` resets -- and falls back to ``ru_maxrss`` where there is no
``/proc``.
"""

from __future__ import annotations

import json
import resource
import sys
import tempfile


def _maxrss_bytes() -> int:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss) if sys.platform == "darwin" else int(rss) * 1024


def _vmhwm_bytes() -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def main(argv: list[str]) -> int:
    mode = argv[0]
    import slabsph

    n_all = 0
    if mode == "hydro":
        from .cases_steps import hydro_simulation

        sim = hydro_simulation(int(argv[1]), int(argv[2]), tempfile.gettempdir())
        sim.step()
        n_all = sim.neutrals.n
    elif mode == "twofluid":
        from .cases_steps import SEED_CONFIG, seed_overrides

        cfg = slabsph.load_config(SEED_CONFIG, seed_overrides(int(argv[1]), int(argv[2]),
                                                              tempfile.gettempdir(), t_end=0.01))
        sim = slabsph.Simulation(cfg)
        sim.step()
        n_all = sim.neutrals.n + (sim.ions.n if sim.ions is not None else 0)
    elif mode != "idle":
        print(f"unknown mode {mode!r}", file=sys.stderr)
        return 2
    hwm = _vmhwm_bytes()
    maxrss = _maxrss_bytes()
    print(json.dumps({"peak_bytes": hwm if hwm is not None else maxrss, "maxrss_bytes": maxrss,
                      "vmhwm_bytes": hwm, "n": n_all, "mode": mode}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
