"""The paper's formation controller: pure functions of plain values, no I/O, no clocks."""
