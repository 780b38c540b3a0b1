package com.kuka.roboticsAPI.motionModel;

/** Stub: anything move()/moveAsync() take. */
public interface IMotion {
}
