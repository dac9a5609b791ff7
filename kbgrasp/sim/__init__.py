"""The simulated trial: scene, grasp, IK, execution, task tests."""
