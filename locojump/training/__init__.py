"""Training infrastructure: run folders (`runs`), the rsl-rl runner with safe checkpoints (`runner`),
and the train / play entry points of the go2_locojump task (`locojump_task`)."""
