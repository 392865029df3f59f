"""Linear-time copies of the IR that numba's inliner inlines (compile time only).

Numba inlines a function declared ``inline="always"`` (quadctl's `hot` kernels) or an overload
so declared by copying its IR into the caller (`InlineWorker.inline_ir`). It copies the callee's
IR block by block, each block with its own ``copy.deepcopy`` and so its own memo. A variable
(`ir.Var`) copies the scope it belongs to, and the scope holds every variable of the function:
each block's copy copies the whole scope again, O(blocks x variables) for one inlined call, and
``inline_ir`` makes two such copies (the second is returned as the unmutated callee, which both
of numba's callers discard). quadctl's loop inlines kernels into kernels into kernels, so that a
callee's IR has hundreds of blocks and thousands of variables by the time it is copied: those
copies were 63 % of the time to compile one mission loop (profile of `paper-fl`, numba 0.68;
numba issue 8989 describes the copies).

`install` gives the copies of one ``inline_ir`` call one memo: the scope and each variable are
copied once and shared by the copied blocks, as the original blocks share them. The same IR
comes out, and the same machine code (tests/test_jit.py compares both); compiling a mission
loop takes ~5x less time. It changes nothing but the ``copy`` that numba's inliner module uses,
and only inside ``inline_ir``. It is skipped if numba's inliner no longer has that shape, and
``QUADCTL_INLINE_MEMO=0`` turns it off.
"""

from __future__ import annotations

import copy
import functools
import os

from numba.core import inline_closurecall


class _MemoCopy:
    """Stands in for the `copy` module inside numba's inliner: `deepcopy` without a memo of its
    own uses the memo of the ``inline_ir`` call in progress, if any."""

    def __init__(self):
        self.memo = None      # the memo of the inline_ir call in progress, or None
        self.enabled = True

    def deepcopy(self, x, memo=None):
        if memo is None and self.enabled:
            memo = self.memo
        return copy.deepcopy(x, memo)

    def __getattr__(self, name):
        return getattr(copy, name)


MEMO_COPY = _MemoCopy()


def _with_one_memo(inline_ir):
    @functools.wraps(inline_ir)
    def wrapper(self, *args, **kwargs):
        outer, MEMO_COPY.memo = MEMO_COPY.memo, {}
        try:
            return inline_ir(self, *args, **kwargs)
        finally:
            MEMO_COPY.memo = outer

    wrapper.__quadctl_memo__ = True
    return wrapper


def install() -> bool:
    """Give each of numba's ``inline_ir`` calls one copy memo; True if it is (now) in place."""
    if os.environ.get("QUADCTL_INLINE_MEMO", "1") == "0":
        return False
    worker = getattr(inline_closurecall, "InlineWorker", None)
    inline_ir = getattr(worker, "inline_ir", None)
    if inline_ir is None or getattr(inline_closurecall, "copy", None) not in (copy, MEMO_COPY):
        return False
    if not getattr(inline_ir, "__quadctl_memo__", False):
        worker.inline_ir = _with_one_memo(inline_ir)
    inline_closurecall.copy = MEMO_COPY
    return True
