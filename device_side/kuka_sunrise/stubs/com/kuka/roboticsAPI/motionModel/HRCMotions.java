package com.kuka.roboticsAPI.motionModel;

/** Stub: KST FastHandGuiding: {@code lbr.move(HRCMotions.handGuiding())}; [verify] the motion class's name. */
public final class HRCMotions {
    private HRCMotions() {
    }

    public static HandGuidingMotion handGuiding() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
