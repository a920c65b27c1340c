# Sourced by the recording scripts of the shipped reward models (run from the repository root): sets
# SCENARIO_FLAGS for `sonographer demos record`.  Their training data were recorded with the dry 0.3 mm
# acoustic coupling (REWARD_SCENARIO, default docs/reports/reward/thirteenth/scenario_coupling_0p3mm.yaml);
# set REWARD_SCENARIO empty to record with the current default scenario (3 mm gel coupling since the
# thirteenth session).
SCENARIO_FLAGS=()
REWARD_SCENARIO=${REWARD_SCENARIO-docs/reports/reward/thirteenth/scenario_coupling_0p3mm.yaml}
if [ -n "$REWARD_SCENARIO" ]; then SCENARIO_FLAGS=(--scenario "$REWARD_SCENARIO"); fi
