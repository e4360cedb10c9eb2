# The paper's SelfAttentionVO / DeepVO configuration (shared/docs/FACTS.md section 3).
# Frames are resized to 608x184 (W x H); the FlowNetS encoder has its full channel widths,
# so conv6 gives 1024 x 3 x 10 = 30,720 features per frame pair.
name: paper
image_width_px: 608
image_height_px: 184
channel_multiplier: 1.0      # FlowNetS widths 64, 128, 256, 256, 512, 512, 512, 512, 1024
conv_dropout: 0.2            # after every conv block but the last
conv_last_dropout: 0.5       # after conv6
rnn_hidden_size: 1000        # per direction (SelfAttentionVO is bidirectional: 2000 out)
rnn_num_layers: 2
rnn_dropout: 0.5             # Dropout on the LSTM output
attention_layers: 3          # SelfAttentionVO only
attention_heads: 8
attention_dropout: 0.65
between_dropout: 0.5         # Dropout (+ LeakyReLU) after each attention layer
head_hidden_size: 256        # SelfAttentionVO: Linear 2000->256, LeakyReLU, Linear 256->6
