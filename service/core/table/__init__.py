"""The paper's §2.5 and its on-line steps 3–5: a published table set (grid, feasible domain,
regions), the second-order surfaces W_x, W_y, W_z of P_T-C fitted per region, and the
look-up that turns a size into a configuration through steps (ii)–(vii)."""
