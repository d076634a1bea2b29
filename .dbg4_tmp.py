import torch, math, numpy as np
import locojump.reference.transition_batched as tb
from locojump.reference.transition import TransitionConfig
cfg=TransitionConfig()
ops=tb._operators(3,41,'cpu',torch.float64)
s0=torch.tensor([[0,0.31,0.48,-1.26]],dtype=torch.float64); sd=torch.tensor([[0.1,0.3,1.03,0]],dtype=torch.float64)
r=torch.load('.R_tmp.pt')[-3:-2]
print(r.min(), (r<0).sum())
C=ops.C; r=r
y=torch.zeros(1,2,dtype=torch.float64); s=r.abs().clamp(min=1); lam=torch.ones_like(r); eye=torch.eye(2,dtype=torch.float64)
for it in range(40):
    rp=y@C.T+s-r; rd=y+lam@C; mu=(s*lam).mean(-1)
    print(it, rp.abs().max().item(), rd.abs().max().item(), mu.item(), y.tolist())
    w=lam/s; L,info=torch.linalg.cholesky_ex(eye+(C.T*w[:,None,:])@C)
    def newton(rc):
        rhs=-rd-(w*(rp-rc/lam))@C; dy=torch.cholesky_solve(rhs[...,None],L)[...,0]; dl=w*(dy@C.T+rp-rc/lam); return dy,(-rc-s*dl)/lam,dl
    dya,dsa,dla=newton(s*lam); aa=torch.minimum(tb._max_step(s,dsa),tb._max_step(lam,dla))[:,None]
    mua=((s+aa*dsa)*(lam+aa*dla)).mean(-1); sig=(mua/mu).clamp(0,1)**3
    dy,ds,dl=newton(s*lam+dsa*dla-(sig*mu)[:,None]); al=(0.99*torch.minimum(tb._max_step(s,ds),tb._max_step(lam,dl)))[:,None]
    print('   alpha',al.item(),'aff',aa.item(),'sig',sig.item())
    y,s,lam=y+al*dy,s+al*ds,lam+al*dl
print(lam.max(), (lam>1e-6).sum())
