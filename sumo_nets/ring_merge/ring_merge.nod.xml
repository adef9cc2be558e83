<?xml version="1.0" encoding="UTF-8"?>
<nodes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="merge" x="350.00" y="0.00" type="priority"/>
    <node id="acc_end" x="264.45" y="229.28" type="priority"/>
    <node id="dec_start" x="-294.40" y="189.29" type="priority"/>
    <node id="diverge" x="-350.00" y="0.00" type="priority"/>
    <node id="on_ramp_start" x="360.50" y="-350.00" type="dead_end"/>
    <node id="off_ramp_end" x="-360.50" y="-350.00" type="dead_end"/>
</nodes>
