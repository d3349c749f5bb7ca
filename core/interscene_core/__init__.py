"""ROS-free core of InterScene: humanoid, scenes, simulator, rendering and bag I/O."""
