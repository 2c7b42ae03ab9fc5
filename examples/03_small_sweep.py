# %% [markdown]
# # A small sweep: forgetting factor against position
# Four cases of paper-fig7 (shortened) on local Dask worker processes; the table is a DataFrame.
# (As a script the work sits under ``if __name__ == "__main__"``: worker processes import this
# file; in a notebook run the cells as they are.)

# %%
import pathlib

from matplotlib.figure import Figure

import cosim

SWEEP = '''
scenario = "paper-fig7"
[base]
duration = 8.0
"outputs.plots" = false
[grid]
"reference.nominal" = [300, 600]
"controller.forgetting" = [0.95, 0.99]
'''


def main():
    pathlib.Path("sweep.toml").write_text(SWEEP)
    table = cosim.sweep("sweep.toml", workers=1)
    print(table[["param:reference.nominal", "param:controller.forgetting", "verdict", "rms_error_after_counts"]])

    fig = Figure(figsize=(5, 3.5))
    ax = fig.subplots()
    for nominal, grp in table.groupby("param:reference.nominal"):
        ax.plot(grp["param:controller.forgetting"], grp["rms_error_after_counts"], "o-", label=f"beta = {nominal:g}")
    ax.set_xlabel("forgetting factor")
    ax.set_ylabel("RMS error after the switch [counts]")
    ax.legend()
    fig.savefig("sweep.png")
    return table


# %%
if __name__ == "__main__":
    main()
