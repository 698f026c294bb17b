"""The main job in the simulated world as a library (`make demo` runs it through tilde_policy.world_demo):
Block Slide from scripted demonstrations to a closed-loop policy. One module a stage, each importable
on its own; the configuration is tilde_policy.config.configuration_pipeline.DemoConfig.

- rig.py: the virtual rig (or the DeltaHand alone) with the MuJoCo world following the measured joints
- record.py: stage 2, demonstrations by the scripted expert through the TeleHand and twin mode
- train.py: stage 3, the compact policy's configs and its training on the replay buffer
- evaluate.py: stage 4, closed-loop episodes of a checkpoint through the policy runner on the hand
- outputs.py: the stage progress bar, the mp4, the evaluation and demonstration plots
- results.py: what the job measured (EvalEpisode, DemoResult)
- run.py: run_demo (every stage) and evaluate_checkpoint (stage 4 and the figures alone)
"""
