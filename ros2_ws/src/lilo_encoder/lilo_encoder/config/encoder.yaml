# Scene encoder (LiloDriver stage 2): every hyper-parameter of the model, the loss, feature extraction,
# training and evaluation. A checkpoint stores the model/loss sections it was trained with; loading one
# whose schema_version or model section does not match the code is refused (ConfigError).
schema_version: 1

# The 14 nuPlan challenge scenario types (class order of a model trained on all of them).
scenario_types:
  - starting_left_turn
  - starting_right_turn
  - starting_straight_traffic_light_intersection_traversal
  - stopping_with_lead
  - high_lateral_acceleration
  - high_magnitude_speed
  - low_magnitude_speed
  - traversing_pickup_dropoff
  - waiting_for_pedestrian_to_cross
  - behind_long_vehicle
  - stationary_in_traffic
  - near_multiple_vehicles
  - changing_lane
  - following_lane_with_lead
# Types held out of pre-training in the lifelong protocol (met later, in this order).
lifelong_types: [waiting_for_pedestrian_to_cross, near_multiple_vehicles, changing_lane, traversing_pickup_dropoff]

model:
  d_model: 64            # token width of the Transformer
  embed_dim: 64          # dimension of the scene embedding z
  lstm_hidden: 64        # agent / ego history LSTM hidden size
  polyline_hidden: 64    # per-point MLP width before the max-pool
  num_layers: 2          # Transformer encoder layers
  num_heads: 4
  ff_dim: 128            # Transformer feed-forward width
  dropout: 0.1

loss:
  lambda_cls: 0.5        # weight of the cross-entropy term: L = L_PRO + lambda_cls * L_CLS
  margin_pos: 0.1        # m_p: a sample may sit this far (cosine distance) from its own prototype for free
  margin_neg: 1.0        # m_n: other prototypes are pushed at least this far (1.0 = orthogonal)
  aux_weight: 0.0        # optional scene-statistics read-back (0 = the paper's loss; see docs/encoder.md)
  contrastive_weight: 0.0        # optional instance-contrastive term on augmented views (0 = the paper's loss)
  contrastive_temperature: 0.2   # NT-Xent temperature
  contrastive_drop: 0.2          # share of agent / map rows dropped in the augmented view

features:
  iterations: [0, 10, 20, 30]   # scenario iterations sampled per scenario (30 = the tagged frame)

training:
  seed: 0
  epochs: 60             # maximum; early stopping usually ends sooner
  batch_size: 64
  learning_rate: 0.002
  weight_decay: 0.0001
  val_fraction: 0.2      # scenarios (not frames) held out for early stopping
  patience: 8            # epochs without validation improvement before stopping
  threads: 1             # torch CPU threads (1: the shared 2-core machine oversubscribes with more)

evaluation:
  knn_k: 5               # neighbours for the kNN accuracy (frames of the same scenario are excluded)
  dbscan_min_samples: 5
  dbscan_eps: null       # null: the knee of the sorted k-distance curve (k = dbscan_min_samples)
  projection: pca        # pca | tsne
