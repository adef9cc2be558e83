<?xml version="1.0" encoding="UTF-8"?>
<connections xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="ring_2" to="ring_acc" fromLane="0" toLane="1"/>
    <connection from="ring_2" to="ring_acc" fromLane="1" toLane="2"/>
    <connection from="ring_2" to="ring_acc" fromLane="2" toLane="3"/>
    <connection from="on_ramp" to="ring_acc" fromLane="0" toLane="0"/>
    <connection from="ring_acc" to="ring_1" fromLane="1" toLane="0"/>
    <connection from="ring_acc" to="ring_1" fromLane="2" toLane="1"/>
    <connection from="ring_acc" to="ring_1" fromLane="3" toLane="2"/>
    <connection from="ring_1" to="ring_dec" fromLane="0" toLane="1"/>
    <connection from="ring_1" to="ring_dec" fromLane="1" toLane="2"/>
    <connection from="ring_1" to="ring_dec" fromLane="2" toLane="3"/>
    <connection from="ring_dec" to="off_ramp" fromLane="0" toLane="0"/>
    <connection from="ring_dec" to="ring_2" fromLane="1" toLane="0"/>
    <connection from="ring_dec" to="ring_2" fromLane="2" toLane="1"/>
    <connection from="ring_dec" to="ring_2" fromLane="3" toLane="2"/>
</connections>
