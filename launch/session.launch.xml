<?xml version="1.0"?>
<!--
  One session of pneumatic_arc: the bridge, the Kalman filter, the trajectory generator, a controller
  per valve and the recorder, with the parameters `pneumatic-arc experiment` gives them.

    ros2 launch pneumatic_arc session.launch.xml scenario:=/abs/path/sine_moving.yaml bag:=/abs/path/bag
    ros2 launch pneumatic_arc session.launch.xml scenario:=... bag:=... controller:=pid mode:=realtime \
        backend:=udp rig_address:=udp://192.168.1.50:5800

  The session ends when the bridge has run the scenario's periods: the recorder closes its bag and
  exits, and the launch shuts the other nodes down (Ctrl-C ends it earlier; the bag stays readable).
  Every node has stop_with_parent: however ros2 launch ends (SIGKILL included), its nodes stop with it,
  the bridge leaving the valves in the safe state. Every node has use_sim_time: its clock is the session's,
  the /clock the bridge publishes, so the header stamps (session time) and the nodes' clocks agree.
  `pneumatic-arc evaluate BAG` reads the bag.

  composed:=true runs the same nodes in one process (composed_session, as the compose option of `experiment`),
  where the per-period topics are handed over within the process: the layout that holds 1 kHz
  against a rig on a small machine (docs/howto/rig_bringup.md).
-->
<launch>
  <arg name="scenario" description="scenario YAML file (absolute path)"/>
  <arg name="bag" description="bag directory to create (absolute path; must not exist)"/>
  <arg name="controller" default="arc" description="valve B's controller: arc | pid"/>
  <arg name="motion" default="open_loop" description="valve A's controller: open_loop | motion_arc | motion_pid"/>
  <arg name="mode" default="lockstep" description="lockstep | realtime"/>
  <arg name="backend" default="sim" description="sim (the simulator in the bridge) | udp (an I/O target)"/>
  <arg name="rig_address" default="" description="backend udp: the target, udp://HOST:PORT"/>
  <arg name="params_file" default="$(find-pkg-share pneumatic_arc)/config/$(var controller).yaml"
       description="parameter file of the Kalman filter and valve B's controller"/>
  <arg name="motion_params_file" default="$(find-pkg-share pneumatic_arc)/config/$(var motion).yaml"
       description="parameter file of valve A's controller (and the Kalman filter's chamber A and carriage)"/>
  <arg name="composed" default="false" description="true: every node in one process (composed_session)"/>
  <!-- the per-period streams (sensors and valve commands): best effort in real time, where a late message is worthless -->
  <let name="stream_qos" value="$(eval &quot;'best_effort' if '$(var mode)' == 'realtime' else 'reliable'&quot;)"/>

  <node pkg="pneumatic_arc" exec="composed_session" output="screen" on_exit="shutdown" if="$(var composed)">
    <param from="$(var params_file)"/>
    <param from="$(var motion_params_file)"/>
    <param name="scenario_file" value="$(var scenario)"/>
    <param name="sensor_qos" value="$(var stream_qos)"/>
    <param name="stop_with_parent" value="true"/>
    <param name="use_sim_time" value="true"/>
    <param name="command_qos" value="$(var stream_qos)"/>
    <param name="bag_path" value="$(var bag)"/>
    <param name="controller" value="$(var controller)"/>
    <param name="motion_controller" value="$(var motion)"/>
    <param name="params_files" value="[$(var params_file),$(var motion_params_file)]"/>
    <param name="mode" value="$(var mode)"/>
    <param name="backend" value="$(var backend)"/>
    <param name="rig_address" value="$(var rig_address)"/>
    <param name="expected_subscribers" value="2"/>
    <param name="wait_for_recorder" value="true"/>
    <param name="composed" value="true"/>
  </node>
  <group unless="$(var composed)">
    <node pkg="pneumatic_arc" exec="recorder_node" name="recorder_node" output="screen" on_exit="shutdown">
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
      <param name="command_qos" value="$(var stream_qos)"/>
      <param name="bag_path" value="$(var bag)"/>
      <param name="controller" value="$(var controller)"/>
      <param name="motion_controller" value="$(var motion)"/>
      <param name="params_files" value="[$(var params_file),$(var motion_params_file)]"/>
      <param name="background" value="$(eval &quot;'$(var mode)' == 'realtime'&quot;)"/>
    </node>
    <node pkg="pneumatic_arc" exec="kalman_node" name="kalman_node" output="screen">
      <param from="$(var params_file)"/>
      <param from="$(var motion_params_file)"/>
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
    </node>
    <node pkg="pneumatic_arc" exec="trajectory_node" name="trajectory_node" output="screen">
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
    </node>
    <node pkg="pneumatic_arc" exec="$(var motion)_node" name="$(var motion)_node" output="screen">
      <param from="$(var motion_params_file)"/>
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
      <param name="command_qos" value="$(var stream_qos)"/>
    </node>
    <node pkg="pneumatic_arc" exec="$(var controller)_node" name="$(var controller)_node" output="screen">
      <param from="$(var params_file)"/>
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
      <param name="command_qos" value="$(var stream_qos)"/>
    </node>
    <node pkg="pneumatic_arc" exec="plant_node" name="plant_node" output="screen">
      <param name="scenario_file" value="$(var scenario)"/>
      <param name="sensor_qos" value="$(var stream_qos)"/>
      <param name="stop_with_parent" value="true"/>
      <param name="use_sim_time" value="true"/>
      <param name="command_qos" value="$(var stream_qos)"/>
      <param name="mode" value="$(var mode)"/>
      <param name="backend" value="$(var backend)"/>
      <param name="rig_address" value="$(var rig_address)"/>
      <param name="expected_subscribers" value="2"/>
      <param name="wait_for_recorder" value="true"/>
    </node>
  </group>
</launch>
