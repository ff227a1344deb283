"""Which (output, input) pairs of the interface Jacobian one directional-derivative call can read.

The master reads D_j = dF_j/dv_j for every bound pair (force output F_j, rate input v_j). One
call with the unknowns F_j..F_k, the knowns v_j..v_k and the seed (1, ..., 1) returns, for
each F_i, sum_l dF_i/dv_l; when the FMU's ModelStructure says F_i depends on no other v_l of
the run (and no other F_l on v_i), every other term is a structural zero, so the sum is D_i:
the same number, as a standard FMU's derivative is linear in the seed (and ours adds exact
zeros, bit for bit). Pairs are grouped in runs of consecutive ones, so each group reads and
writes contiguous slices of the bound arrays; an output without declared dependencies
("depends on every known") stays alone.
"""

from __future__ import annotations


def feedthrough_groups(outputs: list[str], inputs: list[str], dependencies: dict[str, set[str] | None]) -> list[int]:
    """Sizes of the runs of consecutive pairs one call may read together (they sum to the pairs).
    dependencies: by output name, the names it may depend on, or None (every known)."""
    sizes: list[int] = []
    start = 0
    for j in range(len(outputs)):
        if j > start and any(
            _coupled(outputs[i], inputs[i], outputs[j], inputs[j], dependencies) for i in range(start, j)
        ):
            sizes.append(j - start)
            start = j
    if outputs:
        sizes.append(len(outputs) - start)
    return sizes


def _coupled(out_a: str, in_a: str, out_b: str, in_b: str, dependencies: dict[str, set[str] | None]) -> bool:
    deps_a, deps_b = dependencies.get(out_a), dependencies.get(out_b)
    return deps_a is None or deps_b is None or in_b in deps_a or in_a in deps_b or in_a == in_b or out_a == out_b


def declared_dependencies(model_description) -> dict[str, set[str] | None]:
    """The outputs' dependencies by name from an fmpy model description (FMI 2.0 or 3.0)."""
    return {
        u.variable.name: None if u.dependencies is None else {v.name for v in u.dependencies}
        for u in model_description.outputs
    }
