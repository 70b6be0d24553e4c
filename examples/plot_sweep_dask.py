"""
A small sweep on Dask
=====================

Sweep the wavefront-sensor noise on a tiny grid (16x16 pixels over 8 m, the study's
14 m/s atmosphere) and run every run as a task on a two-worker Dask ``LocalCluster``.
The same call with ``scheduler="tcp://HOST:PORT"`` runs on an existing cluster, and
without either on a local process pool; the command line equivalent is
``lqgfourier sweep CONFIG.toml --dask-local 2``.

The rows go to a tidy CSV as the runs finish; running the same sweep again skips the
runs the CSV already holds, which is how an interrupted sweep resumes.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from lqgfourier.experiments import run_sweep, sweep_config_from_dict
from lqgfourier.plotting import plot_sweep

# %%
# The sweep: the tables of a TOML config (``examples/sweeps/noise.toml`` is a file of
# this form), given here as dicts. Noise is nm RMS per pupil pixel per frame, added to
# the measurements only; every run is also seeded twice, and the seeds are averaged.

config = sweep_config_from_dict(
    {
        "base": {"atmosphere": "single-14", "n": 16, "n_train": 1500, "n_test": 500},
        "predictors": {
            "integrator": {},
            "leaky": {"gain": 0.5},
            "eof_local": {"class": "eof", "local_radius": 1},
        },
        "sweep": {"noise_nm": [0.0, 2.0, 5.0], "seed": [0, 1]},
    },
    source="example",
)
print(f"{len(config.specs)} runs over {config.swept}")

# %%
# Run it on a two-worker ``LocalCluster``. Dask starts its workers as new Python
# processes that import this script, so the code that starts the cluster sits under
# ``if __name__ == "__main__":`` (sphinx-gallery runs examples as ``__main__``).

out_csv = Path(tempfile.mkdtemp(prefix="lqgfourier-sweep-")) / "sweep.csv"
if __name__ == "__main__":
    result = run_sweep(config, out_csv=out_csv, dask_local=2, progress=False)
    print(result.table())

    # A second call finds every run in the CSV and runs nothing.
    again = run_sweep(config, out_csv=out_csv, dask_local=2, progress=False)
    print(f"second call: {again.n_skipped} runs skipped, {again.n_done} run")

    # %%
    # Residual versus noise, averaged over the seeds (error bars: their spread). The
    # quasi-integrator's residual grows as the square root of its noiseless value squared
    # plus the noise variance; the local EOF, fitted on the noisy frames, loses its lead
    # as the noise approaches the frame-to-frame change of the wavefront.

    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    plot_sweep(result, "noise_nm", ax=ax)
    ax.set_title("16x16 single-14, lag 2: residual versus WFS noise")
    plt.show()
