package com.kuka.roboticsAPI.motionModel;

/** Stub: a motion under way (KST: the return of move()). await() and cancel() [verify]. */
public interface IMotionContainer {
    /** [verify] blocks until the motion ended. */
    void await();

    /** [verify] ends the motion (the robot stops and holds). */
    void cancel();
}
