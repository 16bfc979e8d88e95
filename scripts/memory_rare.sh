# Lifelong rare-type measurement: common-only encoder memory from train's 10 common types, then W, N, C, T.
# Usage: bash scripts/memory_rare.sh  (needs data/r: lilo data generate --split train --per-type 12 --out data/r,
# and --split val14 --per-type 4 for the held-out queries). Writes out/rare/*.json.
set -e
cd "$(dirname "$0")/.."
L="nice -n 10 .venv/bin/lilo"
D=data/r
M=out/rare/common.db
mkdir -p out/rare
rm -f $M $M-wal $M-shm out/rare/step_*.json
COMMON="starting_left_turn starting_right_turn starting_straight_traffic_light_intersection_traversal stopping_with_lead high_lateral_acceleration high_magnitude_speed low_magnitude_speed behind_long_vehicle stationary_in_traffic following_lane_with_lead"
RARE="waiting_for_pedestrian_to_cross near_multiple_vehicles changing_lane traversing_pickup_dropoff"
$L memory init --encoder ros2_ws/src/lilo_encoder/lilo_encoder/checkpoints/scene_encoder_common.pt --out $M
$L memory add --memory $M --data $D --split train --types $COMMON --no-simulate --json > out/rare/add_common.json
$L memory measure --memory $M --data $D --query-split val14 --types $RARE > out/rare/step_0_common.json
i=1
for t in $RARE; do
  $L memory add --memory $M --data $D --split train --types $t --no-simulate --json > out/rare/add_$t.json
  $L memory measure --memory $M --data $D --query-split val14 --types $RARE > out/rare/step_${i}_$t.json
  i=$((i+1))
done
echo done
