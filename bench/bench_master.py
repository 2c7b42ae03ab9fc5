"""Wall time and real-time factor of paper-fig7 (20 s simulated) on the built-in CS FMU, and how
the time splits between plant calls (FMU doStep + analog loop), controller updates and the rest.

Baseline in the same process: the bare FMU stepping loop over the same number of fine steps (no
controller, no analog loop arithmetic), so the master's overhead is a ratio, not a raw time; and
the same run with the plant FMU built with today's RODAS4 (``solver="rodas4"``, the method before
issue 15) against the default method (fmu.build.DEFAULT_SOLVER).
Prints figures; asserts nothing.
"""
import time
import warnings



def main():
    import fmu.build as fb

    default = fb.DEFAULT_SOLVER
    walls = {}
    for solver in ("rodas4", default):
        fb.DEFAULT_SOLVER = solver   # the master's built-in plant is build_fmu(2, "cs")
        try:
            print(f"== plant FMU integrator: {solver}")
            walls[solver] = run_once()
        finally:
            fb.DEFAULT_SOLVER = default
    print(f"paper-fig7 unprofiled wall time {default} / rodas4 = {walls[default] / walls['rodas4']:.2f} "
          f"(real-time factor {20.0 / walls[default]:.1f}x against {20.0 / walls['rodas4']:.1f}x)")


def run_once():
    from cosim.master import Master
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper-fig7")
    m = Master(sc).setup()
    res = m.run(profile=True)
    p = res.profile
    n_fine = int(round(sc.duration * sc.rates.control_hz)) * sc.rates.fine_ratio
    print(f"paper-fig7: {sc.duration:g} s simulated, status {res.status}")
    print(f"  wall time            {p['total_s']:.3f} s  -> real-time factor {sc.duration / p['total_s']:.1f}x")
    print(f"  plant (FMU + analog) {p['plant_s']:.3f} s  ({100 * p['plant_s'] / p['total_s']:.0f} %), "
          f"{1e6 * p['plant_s'] / n_fine:.2f} us per fine step")
    print(f"  controller updates   {p['controller_s']:.3f} s  ({100 * p['controller_s'] / p['total_s']:.0f} %), "
          f"{1e6 * p['controller_s'] / (n_fine / sc.rates.fine_ratio):.1f} us per update")
    print(f"  master/recording     {p['other_s']:.3f} s  ({100 * p['other_s'] / p['total_s']:.0f} %)")
    # unprofiled run for the headline figure
    t0 = time.perf_counter()
    Master(sc).setup().run()
    wall = time.perf_counter() - t0
    print(f"  unprofiled run incl. setup: {wall:.3f} s -> {sc.duration / wall:.1f}x real time")

    # baseline: bare stepping of the same FMU, same number of fine steps
    from fmu.build import build_fmu
    from fmu.loader import FmuPlant

    plant = FmuPlant.open(build_fmu(2, "cs"))
    plant.setup(start_values=m.start_values)
    io = plant.bind(["u_valve"], ["beta", "dp"])
    h = sc.Ts / sc.rates.fine_ratio
    u = (m.trim.u,)
    t0 = time.perf_counter()
    for _ in range(n_fine):
        io.step(h, u)
    bare = time.perf_counter() - t0
    plant.close()
    print(f"  baseline bare FMU loop: {bare:.3f} s ({1e6 * bare / n_fine:.2f} us/step); "
          f"master total / bare = {p['total_s'] / bare:.2f}")
    return wall


if __name__ == "__main__":
    main()
