"""What ``fcm-post`` writes, in one place: the columns of its tables, its figures, the keys of
``summary.json``, and how it groups files.  ``fcm-post --help``, the printed tables' headers and
``docs/fcm-post.md`` (``python -m postprocess.reference --markdown``) are made from these;
``tests/test_postprocess_cli.py`` checks that a run writes exactly the documented keys and that
the page matches.  No numpy, no h5py.
"""
from __future__ import annotations

import sys

#: How fcm-post groups the files it is given (name, rule).
GROUPING = [
    ("superposition",
     "a file with two or more loads, and for each of its loads a file with that load alone, on "
     "the same lattice with the same physics (model, numerics, surface, sides, spacing, "
     "background); a file with no loads on that lattice, if given, is the background run "
     "subtracted (else the uniform background)"),
    ("layers",
     "two or more files with the same physics and the same loads relative to their centre, of "
     "different depths: the response at each one's bottom row, the base of a layer of depth H"),
    ("domain size",
     "two such files, one twice as wide and twice as deep as the other: how much the response "
     "on the smaller one's planes changes (profiles aligned on the load)"),
]

#: The columns of the tables of responses on planes (header, meaning).
COLUMNS = [
    ("z / d / H", "the plane: its depth z (horizontal planes), its distance d from the load "
     "point along the force (planes normal to a tilted force), or the depth H of a layer "
     "(base of layers); λ"),
    ("peak", "the largest value of the response, in stress units (a·D·f* = 1): the vertex of "
     "the parabola through the largest sample and the samples one spacing either side"),
    ("position", "where the peak is: x (horizontal planes, layers) or s along the plane "
     "(normal to a force, s = 0 on the force line, growing towards +x), λ"),
    ("w½", "the full width of the response at half its peak, λ"),
    ("left", "the half-width from the peak to the half-maximum crossing on the −x side, λ"),
    ("right", "the same on the +x side; left − right measures the asymmetry, λ"),
    ("skew", "the skewness: third standardised moment of the response taken as a "
     "distribution, over the window around the peak where it is above 5 % of the peak"),
    ("∫resp", "the response integrated along the plane: the force it carries per unit length "
     "(stress units × λ); the applied force while the response stays clear of the sides"),
    ("w½ Flam", "Flamant's width at half maximum at the same points: the same loads on an "
     "isotropic elastic half-plane (1.287 z for a normal load)"),
    ("box err", "the domain rule's estimate of the box error on this plane: the relative max "
     "error of the response that the box's width, depth and spacing make (their measured "
     "errors added); `—` where the rule does not cover the scene, `> rule` for a box smaller "
     "or a spacing coarser than the rule measured (docs/domain-rule.md)"),
    ("row Σσzz·h", "the normal force through the lattice row nearest the plane, "
     "h Σ_i w_i (σ_zz − σ_zz,bg) (w_i = ½ on a side wall's nodes); horizontal planes only"),
    ("row Σσxz·h", "the shear force through that row, h Σ_i w_i (σ_xz − σ_xz,bg)"),
]

#: Under each table: the straight line fitted to the widths.
FIT = ("width fit", "the least-squares line w½ = a·z + b through the planes' widths, and "
       "Flamant's; R² (the coefficient of determination) only from three planes or more, and "
       "no line from fewer than two")

#: The other two tables (header, meaning).
OTHER_COLUMNS = [
    ("superposition: max|joint − sum| / max|joint|",
     "at each depth: the joint run's response minus the sum of the single-load runs' "
     "(each less the background run's, where given), over the joint response's maximum"),
    ("domain size: relative L2, relative max",
     "at each depth: ‖a − b‖₂ / ‖b‖₂ and max|a − b| / max|b| for the response a of the smaller "
     "box and b of the larger one, on the smaller one's points, x measured from each load"),
]

#: The PNG figures (file name, when, what).
FIGURES = [
    ("LABEL_depths.png", "every file with loads",
     "the response σ_zz − σ_zz,bg against x − x₀ on each horizontal plane (x₀ the loads' "
     "force-weighted centre); left inset: each curve divided by its peak against (x − x₀)/z, "
     "with Flamant's at the deepest plane (dashed); right inset: w½ against z with the fitted "
     "lines, model and Flamant. The title names the loads, the box, the spacing and the units"),
    ("LABEL_force_planes.png", "a file with one tilted load",
     "the same on planes normal to the force (f·σ·f − f·σ_bg·f against s), insets against s/d"),
    ("LABEL_superposition.png", "a superposition group (LABEL the joint run)",
     "the joint response (solid) and the summed single-load responses (dashed) at each depth, "
     "their difference below"),
    ("layers_LABEL.png", "a layers group (LABEL its shallowest file)",
     "the response at the base of each layer against x − x₀, insets as above against H"),
    ("LABEL_bands.png", "a Monte-Carlo file with loads",
     "the mean response on each plane with its band of ± 2 standard errors, a continuum "
     "file of the same scene dashed"),
    ("LABEL_forces.png", "a Monte-Carlo file with force planes",
     "P(v), v = f/⟨f⟩ the vertical force on a node over its mean, on each force plane, log "
     "scale, with the q-model's 4 v e^(−2v)"),
    ("LABEL_constitutive.png", "--constitutive, a file with loads",
     "the large-scale relation's fit in squares tiling the domain: its residual and ν"),
]

#: The keys of summary.json: (path, meaning).  ``<label>`` is a file's label (its name without
#: .h5, made unique with _2, _3, ...); ``[]`` an element of a list; ``<series>``, ``<stats>``
#: and ``<fit>`` the objects described under those names.
SUMMARY_KEYS = [
    ("analysis", "how the summary was made"),
    ("analysis.program", "`fcm-post`"),
    ("analysis.version", "fcm-post's version (fcm-petsc's)"),
    ("analysis.tolerance", "the box error the default planes stay below (--tolerance)"),
    ("analysis.constitutive", "whether --constitutive was given"),
    ("analysis.command", "the command line"),
    ("files", "one entry per file, by label"),
    ("files.<label>", "one file's analysis"),
    ("files.<label>.path", "the file as given"),
    ("files.<label>.nx", "nodes per row"),
    ("files.<label>.nz", "rows"),
    ("files.<label>.spacing", "node spacing h, λ"),
    ("files.<label>.depth", "depth of the bottom row, (nz − 1) h √3/2, λ"),
    ("files.<label>.width", "the scene's width, λ"),
    ("files.<label>.lateral", "the sides: open, periodic or wall"),
    ("files.<label>.domain_rule", "\"\" where the domain rule covers the scene, else why not"),
    ("files.<label>.loads", "the scene's loads"),
    ("files.<label>.loads[].x", "load centre on the surface, λ"),
    ("files.<label>.loads[].force", "force per unit length (stress units × λ)"),
    ("files.<label>.loads[].angle", "degrees from the surface (90 normal)"),
    ("files.<label>.loads[].width", "Gaussian standard deviation, λ (0 a point load)"),
    ("files.<label>.solver", "the file's `solver` group, attribute by attribute "
     "(docs/output.md), and its residual history"),
    ("files.<label>.provenance", "the file's root attributes but the scene and arrays "
     "(docs/output.md)"),
    ("files.<label>.force_balance", "the force through every lattice row"),
    ("files.<label>.force_balance.depth", "each row's depth, λ"),
    ("files.<label>.force_balance.normal", "h Σ_i w_i (σ_zz − σ_zz,bg) of each row"),
    ("files.<label>.force_balance.shear", "h Σ_i w_i (σ_xz − σ_xz,bg) of each row"),
    ("files.<label>.force_balance.applied_normal", "Σ F sin α of the loads"),
    ("files.<label>.force_balance.applied_shear", "Σ F cos α of the loads"),
    ("files.<label>.force_balance.normal_deviation", "normal − applied_normal, each row"),
    ("files.<label>.force_balance.shear_deviation", "shear − applied_shear, each row"),
    ("files.<label>.force_balance.max_normal_deviation", "the largest |normal_deviation|"),
    ("files.<label>.force_balance.max_shear_deviation", "the largest |shear_deviation|"),
    ("files.<label>.depth_planes", "a <series> on horizontal planes (null without loads)"),
    ("files.<label>.force_planes", "a <series> on planes normal to the force, with `angle` "
     "(null unless the file has one tilted load)"),
    ("files.<label>.force_planes.angle", "the load's angle, degrees"),
    ("superposition", "one entry per superposition group"),
    ("superposition[].joint", "label of the file with several loads"),
    ("superposition[].singles", "labels of its single-load files, in the joint file's order"),
    ("superposition[].background", "label of the file without loads, or null"),
    ("superposition[].checks", "one entry per depth"),
    ("superposition[].checks[].depth", "z, λ"),
    ("superposition[].checks[].ratio", "max|joint − sum| / max|joint|"),
    ("superposition[].checks[].max_difference", "max|joint − sum|, stress units"),
    ("layers", "one entry per layers group: a <series> over the layers' depths H, with"),
    ("layers[].files", "labels of the files, shallowest first"),
    ("domain_size", "one entry per pair of files, one twice as wide and deep as the other"),
    ("domain_size[].small", "label of the smaller box"),
    ("domain_size[].large", "label of the larger box"),
    ("domain_size[].changes", "one entry per depth"),
    ("domain_size[].changes[].depth", "z, λ"),
    ("domain_size[].changes[].relative_l2", "‖a − b‖₂ / ‖b‖₂"),
    ("domain_size[].changes[].relative_max", "max|a − b| / max|b|"),
    ("domain_size[].changes[].max_difference", "max|a − b|, stress units"),
    ("figures", "the PNG files written, names relative to --out"),
    ("monte_carlo", "the Monte-Carlo files among them (table below; {} without them)"),
    ("<series>.levels", "the planes: z, d or H (λ), as the table's first column"),
    ("<series>.box_error", "the domain rule's box error at each plane (null: no estimate; "
     "the base of a layer for layers)"),
    ("<series>.stats", "a <stats> per plane, the model's response"),
    ("<series>.elastic_stats", "a <stats> per plane, Flamant's at the same points"),
    ("<series>.fit", "a <fit> of the model's widths against the levels"),
    ("<series>.elastic_fit", "a <fit> of Flamant's widths"),
    ("<series>.row_force", "the row nearest each horizontal plane (depth planes only)"),
    ("<series>.row_force.row_depth", "that row's depth, λ"),
    ("<series>.row_force.normal", "its h Σ w (σ_zz − σ_zz,bg)"),
    ("<series>.row_force.shear", "its h Σ w (σ_xz − σ_xz,bg)"),
    ("<stats>.peak", "column peak"),
    ("<stats>.position", "column position"),
    ("<stats>.fwhm", "column w½"),
    ("<stats>.left", "column left"),
    ("<stats>.right", "column right"),
    ("<stats>.skewness", "column skew"),
    ("<stats>.skew_window", "[from, to]: the window of the skewness, as position"),
    ("<stats>.force", "column ∫resp"),
    ("<fit>.slope", "a of w½ = a·level + b (null from fewer than two points)"),
    ("<fit>.intercept", "b, λ"),
    ("<fit>.r2", "R² (null from fewer than three points)"),
    ("<fit>.points", "how many planes the line was fitted to"),
]
#: The section ``constitutive`` of summary.json, written with --constitutive (path, meaning):
#: ``<check>`` is one check of the large-scale relation (``postprocess.constitutive.summary``).
CONSTITUTIVE_KEYS = [
    ("constitutive", "one entry per file with loads whose relation was checked, by label"),
    ("constitutive.<label>.bins", "a <check> in annuli about the loads (the printed table)"),
    ("constitutive.<label>.squares", "a <check> in squares tiling the domain (the map figure)"),
    ("constitutive.<label>.figure", "the map figure's name, or null without squares"),
    ("<check>.label", "the file's label"),
    ("<check>.linearized", "whether the file's equations were linearised"),
    ("<check>.background", "the background P̄, six densities"),
    ("<check>.windows_kind", "`bins` or `squares`"),
    ("<check>.gradient_order", "2 or 4: the order of the lattice gradient of J"),
    ("<check>.derived", "the relation derived at P̄ (docs/constitutive.md)"),
    ("<check>.derived.A", "the shear modulus-like constant A = 2μ_L"),
    ("<check>.derived.B", "λ_L / A"),
    ("<check>.derived.nu", "the pseudo-Poisson ratio ν = B / (1 + 2B)"),
    ("<check>.derived.E", "the pseudo-Young modulus"),
    ("<check>.derived.K", "K_ab,c of σ − σ̄ = K J + L ∇J, [a][b][c]"),
    ("<check>.derived.L", "L_ab,cd, [a][b][c][d]"),
    ("<check>.laws", "power laws c·r^p of the residuals against the windows' distance from "
     "the load, over windows at r ≥ r_min: `theory`, `iso_fit`, `general_fit` (linearised) or "
     "`first`, `local_fit` (nonlinear), each {power, coefficient}; {} from fewer than three"),
    ("<check>.windows", "one entry per window: its place, the fits, residuals"),
    ("<check>.windows[].label", "the window's name (annulus radii or square centre)"),
    ("<check>.windows[].x", "its centre x, λ"),
    ("<check>.windows[].z", "its centre z, λ"),
    ("<check>.windows[].nodes", "how many nodes it holds"),
    ("<check>.windows[].distance", "its nodes' mean distance from the load, λ"),
    ("<check>.windows[].distance_range", "[least, largest] distance, λ"),
    ("<check>.windows[].A", "A fitted in the paper's isotropic form"),
    ("<check>.windows[].B", "B fitted"),
    ("<check>.windows[].nu", "ν fitted"),
    ("<check>.windows[].nu_error", "the fit's standard error of ν"),
    ("<check>.windows[].iso_residual", "‖σ − fit‖ / ‖σ − σ̄‖ of the isotropic fit"),
    ("<check>.windows[].theory_residual", "the same for the derived K, L (nothing fitted)"),
    ("<check>.windows[].J", "the window's mean J (x, z)"),
    ("<check>.windows[].K", "K of the general fit (where it is determined)"),
    ("<check>.windows[].L", "L of the general fit"),
    ("<check>.windows[].general_residual", "residual of the general fit"),
    ("<check>.windows[].general_condition", "condition number of the general fit"),
    ("<check>.windows[].local", "nonlinear files: the local uniform state U(J) and the "
     "residuals of the local relation (docs/constitutive-check.md): `first` of "
     "σ⁰(U(J)) + L(U(J))∇J, `zeroth` of σ⁰(U(J)) alone, `lin` of the linear relation, "
     "`fit` the paper form fitted to σ − σ⁰(U(J)), and the moduli of U(J)"),
]
#: Keys of the constitutive section whose contents are described as a whole.
CONSTITUTIVE_OPAQUE = ("<check>.laws", "<check>.windows[].local")

#: Keys whose contents are the file's own (documented in docs/output.md), not fcm-post's.
OPAQUE = ("files.<label>.solver", "files.<label>.provenance", "monte_carlo")

#: The section ``monte_carlo`` of summary.json, for files written by fcm-mc (path, meaning).
MONTE_CARLO_KEYS = [
    ("monte_carlo.files", "one entry per Monte-Carlo file, by label"),
    ("monte_carlo.files.<label>.attributes", "the file's group `monte_carlo`, attribute by "
     "attribute (docs/output.md)"),
    ("monte_carlo.files.<label>.widths", "one entry per plane (files with loads; --depths, "
     "else 0.2 to 0.7 of the depth)"),
    ("monte_carlo.files.<label>.widths[].depth", "z, λ"),
    ("monte_carlo.files.<label>.widths[].fwhm", "w½ of the mean response, λ"),
    ("monte_carlo.files.<label>.widths[].fwhm_se", "its standard error, a jackknife over the "
     "batch means, λ"),
    ("monte_carlo.files.<label>.force_distributions", "one entry per force plane: the vertical "
     "force on a node, v = f/⟨f⟩"),
    ("monte_carlo.files.<label>.force_distributions[].depth", "the plane's row depth, λ"),
    ("monte_carlo.files.<label>.force_distributions[].mean_count", "the mean number of "
     "oblique chains on a node"),
    ("monte_carlo.files.<label>.force_distributions[].variance", "var v"),
    ("monte_carlo.files.<label>.force_distributions[].skewness", "the skewness of v"),
    ("monte_carlo.files.<label>.force_distributions[].tail2", "P(v > 2)"),
    ("monte_carlo.files.<label>.force_distributions[].tail3", "P(v > 3)"),
    ("monte_carlo.files.<label>.force_distributions[].poisson_tail2", "P(v > 2) for Poisson "
     "chain counts of the same means"),
    ("monte_carlo.files.<label>.force_distributions[].poisson_tail3", "P(v > 3) for them"),
    ("monte_carlo.comparisons", "one entry per Monte-Carlo file and continuum file of the same "
     "scene (domain but the spacing, model, loads): z = (σ_zz,MC − σ_zz) / SE node by node"),
    ("monte_carlo.comparisons[].monte_carlo", "the Monte-Carlo file's label"),
    ("monte_carlo.comparisons[].continuum", "the continuum file's label"),
    ("monte_carlo.comparisons[].omega", "Ω of the Monte-Carlo file"),
    ("monte_carlo.comparisons[].spacing", "its spacing, λ"),
    ("monte_carlo.comparisons[].continuum_spacing", "the continuum file's (interpolated onto "
     "the Monte-Carlo lattice where it differs), λ"),
    ("monte_carlo.comparisons[].max_z", "max |z| over the nodes with a standard error"),
    ("monte_carlo.comparisons[].rms_z", "the rms of z"),
    ("monte_carlo.comparisons[].chi2_dof", "mean z²"),
    ("monte_carlo.comparisons[].beyond_2", "the fraction of nodes with |z| > 2 (4.6 % for "
     "independent normal z)"),
    ("monte_carlo.comparisons[].bias", "the box mean of the σ_zz difference"),
    ("monte_carlo.comparisons[].bias_se", "its standard error (from the batches)"),
    ("monte_carlo.comparisons[].distance", "the rms density difference debiased by the "
     "standard errors, √mean((P − P_c)² − SE²)"),
]
#: Keys of the Monte-Carlo section whose contents are the file's own.
MONTE_CARLO_OPAQUE = ("monte_carlo.files.<label>.attributes",)
#: Objects of the summary that are a <series>, by path.
SERIES_AT = ("files.<label>.depth_planes", "files.<label>.force_planes", "layers[]")

EXAMPLES = [
    ("fcm-post runs/normal.h5 --out runs/post",
     "one file: responses on six planes the domain rule trusts, figures and summary.json"),
    ("fcm-post runs/normal.h5 --depths 4 8 16",
     "responses on the planes named (a warning for any the rule estimates at 1 % or more)"),
    ("fcm-post runs/paper/*.h5 --out runs/paper-post",
     "many files: each alone, then the groups below found among them"),
]


def epilog() -> str:
    """The ``--help`` text after the options: examples, grouping, what is written."""
    lines = ["examples:"]
    for command, what in EXAMPLES:
        lines += [f"  {command}", f"      {what}"]
    lines += ["", "planes: with no --depths, six planes down to the deepest one whose box error "
              "(the domain rule's estimate, docs/domain-rule.md) is below --tolerance; where "
              "the rule does not cover a scene, the upper third of its depth.", "",
              "groups found among the files:"]
    for name, rule in GROUPING:
        lines.append(f"  {name}: {rule}")
    lines += ["", "writes into --out: summary.json and PNG figures; prints one table per "
              "analysis. Every column, figure and key: docs/fcm-post.md."]
    return "\n".join(lines)


def markdown() -> str:
    """``docs/fcm-post.md``."""
    def table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
        return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                *("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows),
                ""]

    return "\n".join([
        "# fcm-post: responses, widths and groups from output files",
        "",
        "<!-- Generated by `python -m postprocess.reference --markdown` from "
        "postprocess/reference.py;",
        "     tests/test_postprocess_cli.py checks that this page matches. -->",
        "",
        "`fcm-post FILE... [--depths Z...] [--distances D...] [--tolerance T] [--constitutive]",
        "[--out DIR]` reads",
        "fcm-run's HDF5 files serially (no MPI, no PETSc) and, for every file with loads,",
        "measures the response (stress minus the background's) on planes: its peak, widths,",
        "asymmetry and the force it carries, beside Flamant's elastic solution. Across the",
        "files it finds superposition, layer and domain-size groups. It prints one table per",
        "analysis, writes PNG figures and `summary.json` into `--out` (default",
        "`fcm-post-out`), and exits 0; a file it cannot read ends it with one line on standard",
        "error and exit status 2. Lengths are in mean free paths λ, stresses in units with",
        "a·D·f* = 1 ([model.md](model.md)). `fcm-post --help` has the same rules in short;",
        "`fcm-post --version` prints the version.",
        "",
        "## Examples",
        "",
        *table(("command", "what"), [(f"`{c}`", w) for c, w in EXAMPLES]),
        "## Which planes",
        "",
        "`--depths Z...` names the horizontal planes (λ; depths below the bottom are skipped",
        "with a note) and `--distances D...` the planes normal to a tilted load. Without",
        "them, fcm-post takes six planes evenly spaced down to the deepest row whose box error",
        "the domain rule ([domain-rule.md](domain-rule.md)) estimates below `--tolerance`",
        "(default 0.01, i.e. 1 %); the tilted load's planes have their centres at those",
        "depths. Where no row is below it, or the rule does not cover the scene (sides other",
        "than open, a bottom wall, the inflow surface, an anisotropic background, the",
        "mean-load boundary), the planes lie in the upper third of the depth and a note on",
        "standard error says why. A named plane whose estimate is at or above the tolerance",
        "gets a warning that names the estimate and the box that would reach it. The rule was",
        "measured for a normal load of force 1: for other loads its estimate is a guide.",
        "",
        "## Groups",
        "",
        *table(("group", "found when"), GROUPING),
        "## The tables",
        "",
        "One table per file and kind of plane, one row per plane:",
        "",
        *table(("column", "meaning"), [(f"`{c}`", m) for c, m in COLUMNS]),
        f"Under each table, `{FIT[0]}`: {FIT[1]}. The other tables:",
        "",
        *table(("table", "meaning"), OTHER_COLUMNS),
        "Each file's heading line gives its box (width × depth in λ), spacing and lattice",
        "(nx × nz nodes), sides, loads and how the solve ended, then the force balance of its",
        "rows in the words of fcm-run's summary.",
        "",
        "## The figures",
        "",
        *table(("file", "written for", "shows"), FIGURES),
        "## summary.json",
        "",
        "Non-finite numbers are written as `null`. `<label>` is a file's name without `.h5`",
        "(made unique with `_2`, `_3`, ...), `[]` an element of a list, and `<series>`,",
        "`<stats>`, `<fit>` the objects described at the end of the table.",
        "",
        *table(("key", "meaning"), [(f"`{k}`", m) for k, m in SUMMARY_KEYS]),
        "## Monte-Carlo files",
        "",
        "Files written by fcm-mc ([monte-carlo.md](monte-carlo.md)) hold ensemble means and are",
        "analysed as every other file; fcm-post also prints their statistics, the width at",
        "half maximum with its standard error on each plane, the force distributions of their",
        "force planes and, against every continuum file of the same scene given with them,",
        "the difference in standard errors. It draws `LABEL_bands.png` and `LABEL_forces.png`",
        "and writes the section `monte_carlo` of summary.json:",
        "",
        *table(("key", "meaning"), [(f"`{k}`", m) for k, m in MONTE_CARLO_KEYS]),
        "## --constitutive",
        "",
        "With `--constitutive`, fcm-post also fits the large-scale relation",
        "σ − σ̄ = K J + L ∇J in windows of every file with loads (method and numbers:",
        "[constitutive-check.md](constitutive-check.md)): it prints a table per file (one row per",
        "annulus about the loads), writes `LABEL_constitutive.png` (the fit in squares tiling",
        "the domain) and adds the section `constitutive` to summary.json:",
        "",
        *table(("key", "meaning"), [(f"`{k}`", m) for k, m in CONSTITUTIVE_KEYS]),
    ])


if __name__ == "__main__":
    if sys.argv[1:] != ["--markdown"]:
        sys.exit("usage: python -m postprocess.reference --markdown")
    sys.stdout.write(markdown())
