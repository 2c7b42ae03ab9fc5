# %% [markdown]
# # Paper Fig. 7 from Python
# Adaptive pole placement (order 2, RLS with forgetting) at midstroke on the built-in plant FMU,
# switched in at 5 s, as in Bobrow & Jabbari's Fig. 7. Run as a script or open as a notebook
# (percent format: Jupytext, VS Code).

# %%
import cosim

sc = cosim.load_scenario("paper-fig7", {"duration": 12.0})
res = cosim.simulate(sc)            # nothing is written to disk
print(res.summary["verdict"], round(res.summary["rms_error_after_counts"], 1), "counts RMS after the switch")

# %%
df = res.to_dataframe()             # the columns of results.csv; units in df.attrs["units"]
print(df[["t_s", "ref_counts", "beta_counts", "u_ctrl_V"]].tail())

# %%
# The Fig. 6-7 layout, the switch at 5 s marked. In Jupyter a cell's last value is shown inline
# (no %matplotlib needed); from a script, res.plot(show=True) opens a window.
fig = res.plot()
fig.savefig("fig7_tracking.png")
fig

# %%
res.plot_estimates().savefig("fig7_estimates.png")

# %%
# every panel into axes of your own figure, e.g. beside another plot
from matplotlib.figure import Figure  # noqa: E402

own = Figure(figsize=(8, 6), layout="constrained")
res.plot(ax=own.subplots(3, 1, sharex=True))
own.savefig("fig7_own_axes.png")

# %%
out = res.save("fig7_run")          # exactly what 'pneumo run paper-fig7' writes
print("written to", out)
