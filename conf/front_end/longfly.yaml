# LongFly-style history-aware front-end: views + instruction + slot memory of past views + past-waypoint encoder.
_target_: dynfly.front_ends.longfly.LongFlyFrontEnd
context_dim: ${size.context_dim}
hidden_dim: 128
tokens: 4                 # context tokens M (context_tokens: true emits [B, M, D], else their mean [B, D])
slots: 4                  # learned memory slots over the past frames
heads: 4
channels: 16
semantic_dim: 4
vocab: 1024
instruction_layers: 0
instruction_pooling: attention
fusion_layers: 1
history: ${data.history}
history_dropout: 0.5      # training: fraction of samples whose history is hidden (the goal must steer)
odometry_scale: 100.0     # metres: odometry positions are divided by this in the goal encoder
odometry_bands: 2         # Fourier bands of the odometry position (wavelengths 2, 4, ... x odometry_scale)
context_tokens: false
intent_weight: 1.0
intent_loss: traveluav    # traveluav | smooth_l1
detach_target: true
freeze: false
checkpoint: null          # a dynfly checkpoint: its front_end.* weights are loaded
