"""Build results/report.md from every results file and plot under a results folder."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py


def main(root: Path) -> None:
    lines = ["# lvdyn report", ""]
    for h5 in sorted(root.glob("*/*.h5")):
        with h5py.File(h5) as f:
            lines += [f"## {h5.parent.name}: {f.attrs['filetype']}", "",
                      f"- command: `{f.attrs['command']}`",
                      f"- tool version {f.attrs['tool_version']}, created {f.attrs['created']}",
                      ""]
            if "/modes/frequency" in f:
                t = f["/modes/time"][()]
                fr = f["/modes/frequency"][()]
                lines += ["| t [s] | " + " | ".join(f"f{i + 1} [Hz]" for i in range(fr.shape[1]))
                          + " |", "|---" * (fr.shape[1] + 1) + "|"]
                lines += [f"| {ti:g} | " + " | ".join(f"{v:.3f}" for v in row) + " |"
                          for ti, row in zip(t, fr, strict=True)]
                lines.append("")
            if "/hopf/locus" in f:
                a = f["/hopf/locus"].attrs
                lines += [f"- Hopf locus: {a['n_branches']} branches, "
                          f"{a['eigen_evaluations']} model evaluations; {a['branch_ends']}"]
                for t, e1, e2, d in zip(f["/hopf/path/crossings/time"][()],
                                        f["/hopf/path/crossings/eps1"][()],
                                        f["/hopf/path/crossings/eps2"][()],
                                        f["/hopf/path/crossings/direction"][()], strict=True):
                    lines.append(f"- path crosses at t = {t:.1f} s, eps = ({e1:.4f}, {e2:.4f}),"
                                 f" becomes {'unstable' if d > 0 else 'stable'}")
                lines.append("")
            if "/trajectory/orbit" in f:
                o = f["/trajectory/orbit"]
                lines.append(
                    f"- orbit reached: {o['perigee_altitude_m'][()] / 1e3:.1f} x "
                    f"{o['apogee_altitude_m'][()] / 1e3:.1f} km at "
                    f"{float(o['inclination_rad'][()]) * 57.29578:.2f} deg (target "
                    f"{o['target_perigee_altitude_m'][()] / 1e3:.0f} x "
                    f"{o['target_apogee_altitude_m'][()] / 1e3:.0f} km at "
                    f"{float(o['target_inclination_rad'][()]) * 57.29578:.2f} deg)")
                lines.append(f"- max dynamic pressure "
                             f"{f['/trajectory/dynamic_pressure'][()].max() / 1e3:.1f} kPa")
                lines.append("")
            if "/sim/case_names" in f:
                for c in f["/sim/case_names"][()]:
                    c = c.decode() if isinstance(c, bytes) else str(c)
                    m = f[f"/sim/{c}/metrics"]
                    lines.append(f"- {c}: " + ", ".join(
                        f"{k} {float(m[k][()]):.4g}" for k in m))
                lines.append("")
            for key in ("summary",):
                if key in f.attrs:
                    lines += [str(f.attrs[key]), ""]
        sub = h5.stem
        for png in sorted(h5.parent.glob(f"{sub}_*.png")):
            lines += [f"![{png.stem}]({png.relative_to(root)})", ""]
    (root / "report.md").write_text("\n".join(lines))
    print(f"wrote {root / 'report.md'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "results"))
