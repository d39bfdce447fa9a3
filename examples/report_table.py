"""Fly the report's table: every case of the RBE 502 report, its published figures beside ours.

    python examples/report_table.py

Prints a Markdown table (the report's iterations, flight time and MSE, then quadsim's). The PD
cases reproduce the report; the report does not give its LQR's input scaling, so the LQR rows are
what its printed weights do on this simulator (docs: "The report's table").
"""

from quadsim.runtime import limit_blas_threads
from quadsim.studies.report import reproduce_table, table_markdown

limit_blas_threads()  # small linear algebra: one BLAS thread is faster
rows = reproduce_table()
print(table_markdown(rows))
pd_diamond = rows[0]
print(f"\nPD diamond: {pd_diamond['iterations']} iterations, {pd_diamond['flight_time_s']:.2f} s, "
      f"MSE {pd_diamond['mse_m2']:.4f} m² (report: 180 iterations, 9 s, MSE 0.012 m²)")
