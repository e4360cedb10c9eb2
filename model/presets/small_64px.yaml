# The small preset at 64x64 (for the epochs-to-best study in model/ci/README.md, where six runs
# to early stopping must fit a CPU): otherwise identical to small.yaml. small.yaml reads:
# A CPU-sized variant built by the same code: square 128x128 frames (Mid-Air frames are square),
# FlowNetS widths divided by 4 (16 ... 256 channels, conv6 gives 256 x 2 x 2 = 1,024 features),
# 128 hidden units per LSTM direction, 4 heads x 2 attention layers. Dropouts as in the paper.
# One stated deviation: attention_residual (x + block(x)); without it SelfAttentionVO's attention
# is uniform at initialisation and training stalls at each window's mean motion (measured; see
# simvo/models/presets.py). The paper preset keeps the authors' architecture.
name: small_64px
image_width_px: 64
image_height_px: 64
channel_multiplier: 0.25
conv_dropout: 0.2
conv_last_dropout: 0.5
rnn_hidden_size: 128
rnn_num_layers: 2
rnn_dropout: 0.5
attention_layers: 2
attention_heads: 4
attention_dropout: 0.65
between_dropout: 0.5
head_hidden_size: 64
attention_residual: true
