# Defaults of the relpose node (relpose_ros/ros/params.py PARAMETERS mirrors these; a test checks they agree).
# Use: ros2 run relpose_ros relpose_node --ros-args --params-file <this file>
/**:
  ros__parameters:
    method: auto              # auto | sdp | 8pt | 8pt+eig (| fast when available)
    robust: ransac            # none | ransac | gnc (ransac: LO-MSAC consensus, then the certified solve on it)
    min_pairs: 8              # fewer pairs -> ERROR diagnostic, no pose
    abs_tol: 1.0e-09          # certified iff gap <= max(abs_tol x smallest weight, rel_tol * cost); <= 1e-6
    rel_tol: 1.0e-06
    queue_size: 1             # read-only; 1 = keep only the newest input, drops counted
    qos_depth: 100            # read-only; reliable keep-last depth of the matches subscription (outputs >= 100)
    reference_frame: ""       # frame_id of relative_pose; empty = the input's frame_id
    max_pairs: 2000           # above it, evenly spaced pairs are kept (0 = no limit)
    publish_uncertified: true # publish a pose for WARN results (uncertified, pure rotation, ambiguous)
    solver_process: true      # read-only; solve in a child process (Clarabel holds the GIL)
    solver_workers: 1         # read-only; concurrent solves, one worker thread (and child) each; answers may come out of order
    solve_timeout: 2.0        # per-solve deadline (s): the solver child is killed and replaced, ERROR solver_timeout
    max_input_age: 1.0        # s since publication: older inputs dropped when dequeued or reached by the solver (counted); 0 = off
    state_period: 1.0         # read-only; s between "<node>: state" diagnostics
    refine: sampson           # sampson: publish the Sampson refinement of the certified optimum | none: the optimum
    focal_px: 0.0             # camera focal length in pixels; 0 = the input's focal_px field, else camera_info_topic's, else unknown (angular threshold 2.5e-3 rad)
    camera_info_topic: ""     # read-only; sensor_msgs/CameraInfo topic: focal_px = sqrt(fx fy) when neither the parameter nor the input has it
    threshold_px: 1.0         # inlier threshold and refinement loss scale in pixels (used with focal_px)
