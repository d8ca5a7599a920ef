"""The anchor: the rows that the window statistics, the block-wise path and the readers that
stream a log count in (a module of its own, so that the settings table can check the block
size against it without importing NumPy).

Window sums restart at every ANCHOR-th row of the log (counted from its first row): the
running sum a window statistic is the difference of starts at the anchor before the
window's last row, less the window's reach. So a statistic at row k is the same sequence of
operations on the same numbers however the log is cut into blocks (blocks start at
anchors: :mod:`tdofdi_cli.blocks`), and a long log's running sums stay short (no
accumulated rounding over hours).
"""

ANCHOR = 8192


def whole_anchors(rows: int) -> int:
    """``rows`` rounded up to a whole number of anchors, at least one (a block's rows)."""
    return max(ANCHOR, -(-int(rows) // ANCHOR) * ANCHOR)
