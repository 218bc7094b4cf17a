# MADDPG (tbde.objectives.MADDPGLoss); Table 1: Adam, lr 1e-3, batch 64, replay 10,000.
name: maddpg
lr_actor: 1.0e-3
lr_critic: 1.0e-3
batch_size: 64           # transitions per update: batch_size / slice_len slices of slice_len steps
slice_len: 8             # LSTM sequences sampled by the SliceSampler
buffer_size: 10000
gamma: 0.95
value_estimator: td0     # td0: TorchRL TD0Estimator | td_lambda: TDLambdaEstimator over the sampled slices
lmbda: 0.9               # td_lambda only
discount: step           # step: gamma per decision | time: gamma ** elapsed seconds (semi-MDP)
tau: 0.01                # SoftUpdate: target <- (1 - tau) target + tau online, after every update
gumbel_tau: 1.0          # straight-through Gumbel-softmax temperature
logit_reg: 1.0e-3
loss_function: l2        # l2 | smooth_l1
grad_clip: 10.0          # max gradient norm (null: none)
reward_scale: 0.01       # rewards x this in the TD target (the paper's reward is ~ -50 per step: Q ~ -10 instead of -1000)
warmup_transitions: 512  # no update before the buffer holds this many
updates_per_batch: 4     # gradient steps per collected batch
