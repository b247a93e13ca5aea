<?xml version="1.0" encoding="UTF-8"?>
<!-- Access control for stepclimb_ros in the sros2 policy format: exactly the topics each node
     publishes and subscribes (test/nodes/test_security_policy.py compares them with the running
     nodes), for the root namespace. One enclave per process: each node alone (ros2 run) and
     the three together (stepclimb-bringup, with the recorder when it records), and stepclimb-record. Every node
     subscribes diagnostics too: it watches for statuses sent in its name. doc/security.md has the keystore set-up. -->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/stepclimb/reference_node">
      <profiles>
        <profile ns="/" node="reference_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>wheel_reference</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>cmd_vel</topic>
            <topic>joint_states</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/stepclimb/joint_state_node">
      <profiles>
        <profile ns="/" node="joint_state_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>joint_states</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>imu</topic>
            <topic>wheel_states</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/stepclimb/wheel_driver_node">
      <profiles>
        <profile ns="/" node="wheel_driver_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>wheel_states</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>wheel_reference</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/stepclimb/bringup">
      <profiles>
        <profile ns="/" node="reference_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>wheel_reference</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>cmd_vel</topic>
            <topic>joint_states</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="joint_state_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>joint_states</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>imu</topic>
            <topic>wheel_states</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="wheel_driver_node">
          <!-- besides its own topics, what every rclpy node does: log, announce and serve its parameters -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>wheel_states</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>wheel_reference</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <profile ns="/" node="stepclimb_recorder">
          <!-- stepclimb-record on the robot: every topic of the package (the ground truth exists only in simulation) -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>cmd_vel</topic>
            <topic>joint_states</topic>
            <topic>wheel_reference</topic>
            <topic>wheel_states</topic>
            <topic>imu</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/stepclimb/recorder">
      <profiles>
        <profile ns="/" node="stepclimb_recorder">
          <!-- stepclimb-record on the robot: every topic of the package (the ground truth exists only in simulation) -->
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>cmd_vel</topic>
            <topic>joint_states</topic>
            <topic>wheel_reference</topic>
            <topic>wheel_states</topic>
            <topic>imu</topic>
            <topic>odom</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
