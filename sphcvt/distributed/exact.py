"""The exact, order-independent sums of the reductions: :mod:`sphcvt.tessellation.exact`
(where the serial evaluator uses them too), re-exported under their distributed name."""

from ..tessellation.exact import (OFFSET, exact_partial, exact_sum, exact_value,  # noqa: F401
                                  tree_reduce)

__all__ = ["exact_partial", "exact_value", "exact_sum", "tree_reduce"]
