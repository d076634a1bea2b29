"""Which batched linear-algebra ops can be captured in a CUDA graph on this machine (prints JSON)."""
import json

import torch

B, n = 1024, 12
A = torch.randn(B, n, n, device="cuda", dtype=torch.float32)
M = A @ A.mT + n * torch.eye(n, device="cuda")
b = torch.randn(B, n, 1, device="cuda")
L = torch.linalg.cholesky(M)
ops = {
    "cholesky_ex": lambda: torch.linalg.cholesky_ex(M)[0],
    "cholesky_solve": lambda: torch.cholesky_solve(b, L),
    "solve_triangular": lambda: torch.linalg.solve_triangular(L, b, upper=False),
    "linalg_solve": lambda: torch.linalg.solve(M, b),
    "lu_factor_ex": lambda: torch.linalg.lu_factor_ex(M)[0],
    "inv_ex": lambda: torch.linalg.inv_ex(M)[0],
    "lu_unpack": lambda: torch.lu_unpack(*torch.linalg.lu_factor_ex(M)[:2])[1],
}
out = {}
for name, fn in ops.items():  # float32, B = 1024, n = 12; a failed capture can spoil the next ones
    try:
        fn()
        torch.cuda.synchronize()
        g = torch.cuda.CUDAGraph()
        s = torch.cuda.Stream()
        s.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(s):
            fn()
        torch.cuda.current_stream().wait_stream(s)
        with torch.cuda.graph(g):
            fn()
        g.replay()
        torch.cuda.synchronize()
        out[name] = "ok"
    except Exception as e:  # noqa: BLE001
        out[name] = f"fail: {str(e).splitlines()[0][:120]}"
print(json.dumps(out, indent=1))
