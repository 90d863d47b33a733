"""The scaling figure: wall time per control step against N, log-log, with the peers' points marked."""

from pathlib import Path

from common import fmt_ratio


def scaling_figure(scaling: dict | None, peers: dict | None, path: Path) -> Path | None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not scaling:
        return None
    fig = Figure(figsize=(8.5, 6.0), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ns = sorted(int(n) for n in scaling["per_n"])
    ms = [scaling["per_n"][n]["median_ms_per_step"] for n in ns]
    ax.loglog(ns, ms, "o-", color="tab:blue", lw=2, ms=6, label="airground: full mission law, UAV at 1 ms")
    for n, m in zip(ns, ms):
        ax.annotate(f"{m:#.3g} ms", (n, m), textcoords="offset points", xytext=(-8, 9), ha="right", fontsize=8,
                    color="tab:blue")
    # A line proportional to N through the N = 1,000 point: the slope that linear cost would have.
    if 1000 in ns:
        ref = ms[ns.index(1000)]
        ax.loglog([ns[0], ns[-1]], [ref * ns[0] / 1000, ref * ns[-1] / 1000], ":", color="0.55", lw=1,
                  label="proportional to N (through N = 1,000)")
    markers = {"robotarium": ("s", "tab:purple"), "irsim_dash": ("^", "tab:orange"),
               "irsim_rvo": ("v", "tab:red"), "pyrvo": ("D", "tab:green"),
               "pyrvo_core": ("d", "tab:olive")}
    if peers:
        side = {}
        for c in peers["comparisons"]:
            marker, color = markers.get(c["key"], ("x", "k"))
            peer_ms = 1e3 / c["peer_steps_per_s"]
            ax.loglog([c["n"]], [peer_ms], marker, color=color, ms=9, ls="none",
                      label=f"{c['peer']} {c['version']}: {peer_ms:,.3g} ms (airground {fmt_ratio(c['ratio'])} faster)")
            side[c["n"]] = 1e3 / c["airground_steps_per_s"]
        if side:
            sn = sorted(side)
            ax.loglog(sn, [side[n] for n in sn], "o", mfc="none", mec="tab:blue", ms=9, ls="none",
                      label="airground measured beside each peer")
    ax.set_xlabel("number of UGVs N")
    ax.set_ylabel("wall time per 10 ms control step (ms)")
    ax.set_title("Ground robots: cost of one control step against team size "
                 f"(medians of {len(scaling['rounds'])} rounds)")
    ax.grid(True, which="major", alpha=0.4)
    ax.grid(True, which="minor", alpha=0.12)
    # Below the axes, so that no point hides behind it.
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    g = scaling.get("cost_growth_1000_to_10000")
    if g:
        ax.text(0.98, 0.03, f"cost(10,000) / cost(1,000) = {g:.1f}x", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=8.5, color="tab:blue")
    fig.savefig(path, bbox_inches="tight")
    return path
