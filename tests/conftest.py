import torch

# One intra-op thread per process: the second core runs a second test worker or seed.
torch.set_num_threads(1)
