"""Mutation check of the numeric core: every mutant must make a test fail.

Each mutant replaces one exact snippet of one file (it must occur there exactly once) in a
temporary copy of the checkout, then runs the tests named for it there; the mutant is
*killed* when they fail (pytest's exit 1), *survives* when they pass, and is *broken* when the
run cannot even start (another exit status: a mutant that no longer applies or does not
import; fix the list). The checkout itself is never modified.

    bash scripts/mutants                 # every mutant; ends with "N of M mutants killed"
    bash scripts/mutants --list          # names and what each one changes
    bash scripts/mutants --only NAME ... # some of them

Exit status 0 when every mutant is killed, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutant:
    name: str
    what: str
    file: str
    find: str
    replace: str
    tests: tuple


P = "o3d_schrodinger/"
T = "tests/"
MUTANTS = (
    Mutant("flip-cotangent-sign", "the NumPy cotangent stiffness with the wrong sign off the "
           "diagonal", P + "discretization/cotangent.py",
           "    data = -w\n    acc = segment_sums(areas[topo.vt_tri], topo.vt_ptr)",
           "    data = w\n    acc = segment_sums(areas[topo.vt_tri], topo.vt_ptr)",
           (T + "discretization/test_laplace_beltrami.py", T + "test_top_level_operator.py")),
    Mutant("mass-over-two", "the lumped mass as half the one-ring area instead of a third",
           P + "discretization/cotangent.py", "    mass = acc / 3.0\n", "    mass = acc / 2.0\n",
           (T + "discretization/test_laplace_beltrami.py", T + "test_top_level_operator.py")),
    Mutant("opencl-cotangent-sign", "the OpenCL row kernel subtracting a half-cotangent it "
           "should add", "kernels/cotangent.cl", "const double w = (0.0 + half_cot[c.x]) + half_cot[c.y];",
           "const double w = (0.0 + half_cot[c.x]) - half_cot[c.y];", (T + "discretization/test_cotangent_rows.py", T + "discretization/test_assembly.py")),
    Mutant("luma-weights", "red and green swapped in the BT.601 intensity", P + "io/record.py",
           "LUMA = np.array([0.299, 0.587, 0.114])", "LUMA = np.array([0.587, 0.299, 0.114])",
           (T + "discretization/test_operators.py", T + "test_pipeline.py")),
    Mutant("emd-ground-distance", "EMD as the L1 distance of the histograms instead of their "
           "cumulative sums (another ground distance)", P + "signature/emd.py",
           "    return float(np.abs(np.cumsum(a - b)).sum())",
           "    return float(np.abs(a - b).sum())", (T + "signature/test_emd.py",)),
    Mutant("emd-renormalise", "EMD renormalising any masses (emd(s, 7 s) == 0 again)",
           P + "signature/emd.py", "        if not abs(total - 1.0) <= HISTOGRAM_TOL:",
           "        if False:", (T + "signature/test_emd.py", T + "io/test_bad_inputs.py")),
    Mutant("spectra-by-emd", "spectra compared by the histogram's distance",
           P + "signature/spectrum.py",
           "        return euclidean_matrix(self.stack(signatures))",
           "        from o3d_schrodinger.signature.emd import pairwise_emd\n"
           "        return pairwise_emd(self.stack(signatures), method=method)",
           (T + "retrieval/measuring/test_distances_follow_kind.py",)),
    Mutant("no-parameter-check", "compare() without the parameter check",
           P + "retrieval/measuring/metrics.py", "    if not allow_mismatch:\n        check_comparable(a.params, b.params)\n",
           "", (T + "retrieval/measuring/test_distances_follow_kind.py",)),
    Mutant("nearest-counts-self", "a query retrieving itself", P + "retrieval/measuring/metrics.py",
           "    return order[order != i]", "    return order",
           (T + "retrieval/measuring/test_retrieval_metrics.py",)),
    Mutant("parts-spectrum-not-weyl", "the parts' spectrum without Weyl's 4 pi j",
           P + "signature/parts.py", "    return np.log(np.maximum(lam[1:] * float(area) / (4.0 * np.pi * j), 1e-6))",
           "    return np.log(np.maximum(lam[1:] * float(area), 1e-6))",
           (T + "signature/test_parts_signature.py",)),
    Mutant("parts-shape-without-mass", "the coordinates projected without the mass matrix",
           P + "signature/parts.py", "    c = np.asarray(eigenvectors, dtype=np.float64).T @ (m[:, None] * x)",
           "    c = np.asarray(eigenvectors, dtype=np.float64).T @ x",
           (T + "signature/test_parts_signature.py",)),
    Mutant("parts-resolvent-without-potential", "the colours and survival diffused without "
           "the texture potential", P + "signature/parts.py",
           "    H = (K + sp.diags(m * V)).tocsr()", "    H = K.tocsr()",
           (T + "signature/test_parts_signature.py",)),
    Mutant("parts-potential-unscaled", "the potential's shifts not scaled by the area",
           P + "signature/parts.py", "    return (mu[1:] - lam[1:]) * float(area)",
           "    return mu[1:] - lam[1:]", (T + "signature/test_parts_signature.py",)),
    Mutant("parts-units-ignored", "the parts' distance without their units",
           P + "signature/parts.py", "        out[name] = float(w) / PART_SCALES[name]",
           "        out[name] = float(w)", (T + "signature/test_parts_signature.py",)),
    Mutant("cloud-normals-ignored", "point-cloud neighbourhoods that ignore the normals",
           P + "discretization/pointcloud.py", "NORMAL_COS = 0.3\n", "NORMAL_COS = -2.0\n",
           (T + "discretization/test_cloud_normals.py",)),
    Mutant("cloud-orientation-check-blind", "every pair of opposite normals counted as flipped",
           P + "discretization/pointcloud.py",
           "    flipped = opposite & (np.sign(a) != np.sign(b))", "    flipped = opposite",
           (T + "discretization/test_cloud_normals.py",)),
    Mutant("d2-over-max", "D2 distances over their largest instead of their mean",
           P + "retrieval/measuring/baselines.py", "    r = d / d.mean()", "    r = d / d.max()",
           (T + "retrieval/measuring/test_realbench.py",)),
    Mutant("identity-hits-always", "every copy counted as finding its original",
           P + "retrieval/measuring/realbench.py", '"hits": int(np.sum(nearest == np.arange(n))),',
           '"hits": n,', (T + "retrieval/measuring/test_realbench.py",)),
    Mutant("spectrum-without-area", "ShapeDNA without the area normalisation",
           P + "signature/spectrum.py", "    return lam * float(area) / np.arange(1, lam.size + 1)",
           "    return lam / np.arange(1, lam.size + 1)",
           (T + "test_pipeline.py", T + "discretization/test_laplace_beltrami.py")),
    Mutant("histogram-bins-shifted", "every distance binned one bin too high",
           P + "signature/histogram.py",
           "    idx = np.minimum((r * (bins / top)).astype(np.int64), bins - 1)",
           "    idx = np.minimum((r * (bins / top)).astype(np.int64) + 1, bins - 1)",
           (T + "signature/test_signature_units.py",)),
    Mutant("smoothing-skipped", "the texture gradient taken of the raw intensity (no smoothing)",
           P + "pipeline.py",
           "grad = disc.gradient_norm(heat_smooth(disc.stiffness, intensity, tau, mass=disc.mass,",
           "grad = disc.gradient_norm(intensity + 0 * heat_smooth(disc.stiffness, intensity, tau, mass=disc.mass,",
           (T + "io/test_uvtexture_smoothing.py", T + "test_pipeline.py")),
    Mutant("potential-scaled", "the potential ten times stronger than alpha0 / area",
           P + "pipeline.py", "    alpha = options.alpha0 * kappa / disc.area",
           "    alpha = 10.0 * options.alpha0 * kappa / disc.area", (T + "test_pipeline.py",)),
    Mutant("potential-without-mass", "the potential added to the stiffness without the mass "
           "matrix (K + V instead of K + M V)", P + "pipeline.py",
           'S = (sp.csr_matrix(L) + sp.diags(mass * V, format="csr"))',
           'S = (sp.csr_matrix(L) + sp.diags(V, format="csr"))', (T + "test_pipeline.py",)),
    Mutant("eigen-order-reversed", "the eigenpairs returned in descending order",
           P + "spectral/spectrum.py",
           '    order = np.argsort(vals, kind="stable")\n    if not np.array_equal(order, np.arange(order.size)):  # the block',
           '    order = np.argsort(-vals, kind="stable")\n    if not np.array_equal(order, np.arange(order.size)):  # the block',
           (T + "spectral/test_spectrum.py",)),
    Mutant("texture-scale-not-in-key", "texture_scale left out of the cache key: a second run "
           "with another texture_scale reads the first run's signature", P + "retrieval/storing/keys.py",
           "    return key_options(params)",
           '    return {k: v for k, v in key_options(params).items() if k != "texture_scale"}',
           (T + "test_tables.py::test_every_option_that_changes_a_signature_changes_its_cache_key",)),
    Mutant("parts-survival-before-colour", "the parts signature storing its survival part before "
           "its colour part", P + "signature/parts.py",
           "    return [spectrum, shape, colour, survival, shifts]",
           "    return [spectrum, shape, survival, colour, shifts]",
           (T + "test_tables.py::test_each_slice_of_a_signature_is_the_part_it_is_named_for",)),
    Mutant("cloud-stiffness-x3", "the point cloud's stiffness three times too large",
           P + "discretization/pointcloud.py", "    return K / 3.0, mass / 3.0, tri, topo",
           "    return K, mass / 3.0, tri, topo", (T + "discretization/test_pointcloud.py",)),
    Mutant("operator-over-repaired-vertices", "o3s.laplacian over the repaired vertices, not "
           "the ones given", P + "pipeline.py", "    return _matrices(_given_operator(given, build))",
           "    return _matrices(_repaired_operator(given, build))", (T + "test_operator_api.py",)),
    Mutant("vertex-map-identity", "laplacian(repair=True) returning 0..n-1 as the vertex map",
           P + "pipeline.py", "    vmap = np.asarray(disc.data.vertex_map, dtype=np.int64)",
           "    vmap = np.arange(disc.n)", (T + "test_operator_api.py",)),
    Mutant("as-mesh-own-min-component", "as_mesh keeping every fragment by default (its own "
           "min_component default)", P + "io/mesh.py",
           "            min_component: float = MIN_COMPONENT, warn: bool = True) -> InputRecord:",
           "            min_component: float = 0.0, warn: bool = True) -> InputRecord:", (T + "test_operator_api.py",)),
    Mutant("mass-as-a-vector", "cotangent_operator returning the mass's diagonal, not M",
           P + "discretization/cotangent.py", "    return S, mass_matrix(areas)",
           "    return S, areas", (T + "test_operator_api.py",)),
    Mutant("eigenpairs-ignores-M", "eigenpairs(S, k, M) solving the standard problem",
           P + "spectral/spectrum.py", "    mass = M if M is not None else mass",
           "    mass = mass", (T + "test_operator_api.py",)),
    Mutant("mass-keyword-silent", "eigenpairs(mass=) without its FutureWarning",
           P + "spectral/spectrum.py", "                      FutureWarning, stacklevel=2)",
           "                      UserWarning, stacklevel=2)", (T + "test_operator_api.py",)),
    Mutant("user-potential-dropped", "schrodinger_operator(V=) ignoring the caller's V on a mesh",
           P + "pipeline.py", "        V = _user_potential(V, v.shape[0])", "        V = None",
           (T + "test_operator_api.py",)),
    Mutant("user-potential-without-mass", "the caller's V added without the mass (K + V)",
           P + "pipeline.py", "        S = (S + mass_matrix(mass * V)).tocsr()",
           "        S = (S + mass_matrix(V)).tocsr()", (T + "test_operator_api.py",)),
    Mutant("points-array-not-a-cloud", "an (n, 3) array alone not taken as a point cloud",
           P + "pipeline.py", "    return a.ndim == 2 and a.shape[1] == 3",
           "    return False and a.ndim == 2 and a.shape[1] == 3", (T + "test_operator_api.py",)),
    Mutant("repeated-triangles-counted-twice", "a repeated triangle let through the operator "
           "over the vertices given", P + "pipeline.py", "    if op.repeated:", "    if False:",
           (T + "test_operator_api.py",)),
    Mutant("seam-kept-silently", "vertices at one position kept apart without the warning",
           P + "pipeline.py", "    if dups:", "    if False:", (T + "test_operator_api.py",)),
    Mutant("discretization-mass-vector", "Discretization.M giving the diagonal, not the matrix",
           P + "discretization/base.py",
           "        return None if self.mass is None else mass_matrix(self.mass)",
           "        return None if self.mass is None else self.mass", (T + "test_operator_api.py",)),
    Mutant("direct-rows-sign", "the direct kernel's off-diagonal entries with the wrong sign",
           "kernels/direct.cl", "            data[pos] = -sum;", "            data[pos] = sum;",
           (T + "discretization/test_device_topology.py", T + "test_operator_api.py")),
    Mutant("direct-boundary-blind", "the direct kernel finding no boundary vertex",
           "kernels/direct.cl", "            single |= a == start;", "            single |= 0;",
           (T + "discretization/test_device_topology.py",)),
    Mutant("device-pairs-second-corner", "the device tables' second opposite corner never "
           "written", "kernels/topology.cl", "if (a - start == 1) entry_pairs[pos].y = corner;",
           "if (a - start == 2) entry_pairs[pos].y = corner;", (T + "discretization/test_device_topology.py",)),
    Mutant("learned-scores-in-sample", "evaluate --weights learn scoring the weights fitted on "
           "every label (in-sample) instead of the leave-one-out rows",
           P + "retrieval/measuring/evaluation.py",
           "    fitted = fit_weights(mats, labels, prior, starts=starts)\n",
           "    fitted = fit_weights(mats, labels, prior, starts=starts)\n"
           "    D = sum(fitted[p] * mats[p] for p in mats)\n",
           (T + "signature/test_learned_weights.py",)),
    Mutant("learned-folds-see-the-query", "each leave-one-out fold fitted with its own query",
           P + "signature/learning.py", "        rest = np.flatnonzero(np.arange(N) != i)\n",
           "        rest = np.arange(N)\n", (T + "signature/test_learned_weights.py",)),
    Mutant("learned-weights-unbounded", "the weight fit without its bounds w >= 0",
           P + "signature/learning.py", "bounds=[(0.0, None)] * w0.size",
           "bounds=[(None, None)] * w0.size", (T + "signature/test_learned_weights.py",)),
    Mutant("query-ignores-stored-weights", "a query of an index with learned weights ranking by "
           "the kind's default task", P + "retrieval/storing/index.py",
           "        elif weights is not None or spec is None:\n",
           "        elif True:\n", (T + "retrieval/storing/test_index_weights.py",)),
    Mutant("local-full-transport", "the local signature's transport moves all the mass (no "
           "partial matching)", P + "signature/local.py", "SHARED = 0.5\n", "SHARED = 1.0\n",
           (T + "signature/test_local_signature.py",)),
    Mutant("local-no-shift", "local signatures compared at one time only (no log-time shift)",
           P + "signature/local.py", "WINDOW, MAX_SHIFT = 3, 3\n", "WINDOW, MAX_SHIFT = 3, 0\n",
           (T + "signature/test_local_signature.py",)),
    Mutant("local-raw-colours", "the local colours diffused as they are, not their pooled ranks",
           P + "signature/local.py", "    R = pooled_ranks(colors, m)\n",
           "    R = np.asarray(colors, dtype=np.float64)\n",
           (T + "signature/test_local_signature.py",)),
    Mutant("local-drift-unscaled", "the drift feature not divided by the local spread",
           P + "signature/local.py",
           "drift / np.sqrt(np.maximum(g.sum(axis=2), 1e-300))", "drift",
           (T + "signature/test_local_signature.py",)),
)


def _copy_checkout(dest: Path) -> None:
    """The tracked and untracked-but-not-ignored files of the checkout, copied to ``dest``."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout.splitlines()
    for rel in files:
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    shared = ROOT.parent / "shared"
    if shared.is_dir() and not (dest.parent / "shared").exists():
        (dest.parent / "shared").symlink_to(shared)  # the tests read ../shared/data


def check_mutant(m: Mutant, root: Path = ROOT) -> str | None:
    """Why the mutant cannot be applied to the files under ``root`` (None when it can)."""
    path = root / m.file
    if not path.is_file():
        return f"{m.file} does not exist"
    count = path.read_text(encoding="utf-8").count(m.find)
    if count != 1:
        return f"its snippet occurs {count} times in {m.file} (exactly once is needed)"
    for t in m.tests:
        if not (root / t.split("::")[0]).is_file():
            return f"its test {t} does not exist"
    return None


def run_mutant(m: Mutant, work: Path, python: str, timeout: float) -> tuple[str, float, str]:
    path = work / m.file
    original = path.read_text(encoding="utf-8")
    path.write_text(original.replace(m.find, m.replace), encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(work), PYTHONDONTWRITEBYTECODE="1")
    env.pop("CI", None)  # a mutant must fail the tests themselves, not a CI gate
    start = time.perf_counter()
    try:
        r = subprocess.run([python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                            "-m", "not tosca", *m.tests], cwd=work, env=env, capture_output=True,
                           text=True, timeout=timeout)
        code, tail = r.returncode, (r.stdout + r.stderr).strip().splitlines()[-1:]
    except subprocess.TimeoutExpired:
        code, tail = 1, ["timed out (counted as killed)"]
    finally:
        path.write_text(original, encoding="utf-8")
    outcome = {0: "SURVIVED", 1: "killed"}.get(code, f"BROKEN (pytest exit {code})")
    return outcome, time.perf_counter() - start, tail[0] if tail else ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant")
    ap.add_argument("--python", default=sys.executable, help="the interpreter that runs pytest")
    args = ap.parse_args(argv)
    if os.sep in args.python:  # a relative path must survive the change of folder
        args.python = os.path.abspath(args.python)
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    if args.only and len(chosen) != len(set(args.only)):
        ap.error(f"unknown mutant(s): {sorted(set(args.only) - {m.name for m in MUTANTS})}")
    if args.list:
        for m in chosen:
            print(f"{m.name:<28} {m.file}: {m.what}")
        return 0
    bad = [(m.name, why) for m in chosen if (why := check_mutant(m)) is not None]
    for name, why in bad:
        print(f"mutant {name}: {why}", file=sys.stderr)
    killed = 0
    with tempfile.TemporaryDirectory(prefix="o3ds-mutants-") as tmp:
        work = Path(tmp) / "checkout"
        _copy_checkout(work)
        for m in chosen:
            if any(name == m.name for name, _ in bad):
                print(f"{m.name:<28} BROKEN (does not apply)")
                continue
            outcome, seconds, tail = run_mutant(m, work, args.python, args.timeout)
            killed += outcome == "killed"
            print(f"{m.name:<28} {outcome:<10} {seconds:6.1f} s  {tail}", flush=True)
    print(f"{killed} of {len(chosen)} mutants killed")
    return 0 if killed == len(chosen) else 1


if __name__ == "__main__":
    sys.exit(main())
