"""Text tables: columns as wide as their widest cell, no trailing spaces."""

from genomz.table import table


def test_columns_are_padded_to_their_widest_cell_but_the_last_one_is_not():
    rows = [["Move", "function", "to: float"], ["GotoPosition", "activity", ""], ["Stop", "function"]]
    assert table(rows) == [
        "  Move          function  to: float",
        "  GotoPosition  activity",
        "  Stop          function",
    ]
    assert table([["a", "b"]], indent="    ") == ["    a  b"]
    assert table([]) == []


def test_columns_of_numbers_may_be_aligned_to_the_right():
    rows = [("topic", "count", "schema"), ("demo/Mobile", "12", "demo/Mobile"), ("t/@clock", "1500", "clock")]
    assert table(rows, right=(1,)) == [
        "  topic        count  schema",
        "  demo/Mobile     12  demo/Mobile",
        "  t/@clock      1500  clock",
    ]
