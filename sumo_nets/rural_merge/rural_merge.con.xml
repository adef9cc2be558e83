<?xml version="1.0" encoding="UTF-8"?>
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="main_s" to="main_up" fromLane="0" toLane="0"/>
    <connection from="main_s" to="main_up" fromLane="1" toLane="1"/>
    <connection from="main_up" to="main_acc" fromLane="0" toLane="1"/>
    <connection from="main_up" to="main_acc" fromLane="1" toLane="2"/>
    <connection from="on_ramp" to="main_acc" fromLane="0" toLane="0"/>
    <connection from="main_acc" to="main_down" fromLane="1" toLane="0"/>
    <connection from="main_acc" to="main_down" fromLane="2" toLane="1"/>
</connections>
