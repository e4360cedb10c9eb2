# The small preset at 64x64: the CI checkpoints (model/ci/README.md) and the epochs-to-best study,
# where an epoch costs ~14 s instead of 2-3 min at 128 px on 2 cores. Otherwise identical to
# small.yaml: FlowNetS widths divided by 4 (16 ... 256 channels; at 64x64 conv6 gives 256 x 1 x 1 =
# 256 features), 128 hidden units per LSTM direction, 4 heads x 2 attention layers, the paper's
# dropouts, and small's one stated deviation, attention_residual (x + block(x); see small.yaml).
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
